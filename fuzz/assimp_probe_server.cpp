// The glTF fuzz target's assimp probe (dama::io::set_assimp_probe), in a small process of its own:
// a fork of this process is cheap, a fork of the instrumented fuzz target (~300 MB, page tables
// copied, the sanitizer's tables locked and touched) cost ~90 % of each input's time.
// Reads requests "<aiPostProcessSteps flags> <path>" on stdin, one a line; a child reads each path
// with assimp and exits; answers each with that child's waitpid status, one a line, on stdout.
// Built without sanitizers, so assimp runs here as under a release dama, with the importers of
// the file's extension only, as dama reads it (dama/io/assimp_importers.h).
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <assimp/Importer.hpp>
#include <cerrno>
#include <iostream>
#include <sstream>
#include <string>

#include "dama/io/assimp_importers.h"

namespace {

int read_in_a_child(const std::string& path, unsigned flags) {
  const pid_t child = fork();
  if (child < 0) return 0;  // no probe possible: the fuzz target's read itself follows
  if (child == 0) {
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, STDOUT_FILENO);  // stdout is the answer pipe
    dup2(null, STDERR_FILENO);
    Assimp::Importer importer;
    dama::io::keep_importers_of(importer, dama::io::assimp_extension(path));
    importer.ReadFile(path, flags);
    _exit(0);
  }
  int status = 0;
  while (waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

}  // namespace

int main() {
  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream request(line);
    unsigned flags = 0;
    request >> flags;
    std::string path;
    std::getline(request >> std::ws, path);
    std::cout << read_in_a_child(path, flags) << std::endl;
  }
  return 0;
}

// `dama import`'s mesh reader (assimp) on binary glTF: parts, materials, embedded textures.
// The assimp crash probe runs in assimp_probe_server (built beside this target): everything else,
// the length checks and the real read included, runs here under the sanitizers.
#include <spawn.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <string>

#include "dama/importer/subject_mesh.h"
#include "dama/io/mesh_import.h"
#include "fuzz_support.h"

extern char** environ;

namespace {

int to_server = -1;
int from_server = -1;

[[noreturn]] void the_server_is_gone() {
  std::fprintf(stderr, "fuzz_gltf: the assimp probe server stopped answering\n");
  _exit(3);
}

// Raw reads and writes, retried on EINTR: libFuzzer's timer signal interrupts them.
int ask_the_probe_server(const std::filesystem::path& path, unsigned flags) {
  const std::string request = std::to_string(flags) + " " + path.string() + "\n";
  for (std::size_t sent = 0; sent < request.size();) {
    const ssize_t n = write(to_server, request.data() + sent, request.size() - sent);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) the_server_is_gone();
    sent += static_cast<std::size_t>(n);
  }
  std::string answer;
  for (char c = 0; c != '\n';) {
    const ssize_t n = read(from_server, &c, 1);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) the_server_is_gone();
    answer += c;
  }
  return std::stoi(answer);
}

void start_the_probe_server() {
  const std::string server =
      (std::filesystem::read_symlink("/proc/self/exe").parent_path() / "assimp_probe_server")
          .string();
  int requests[2], answers[2];
  if (pipe(requests) != 0 || pipe(answers) != 0) {
    std::perror("fuzz_gltf: pipe");
    _exit(3);
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, requests[0], STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&actions, answers[1], STDOUT_FILENO);
  for (const int fd : {requests[0], requests[1], answers[0], answers[1]}) {
    posix_spawn_file_actions_addclose(&actions, fd);
  }
  char* argv[] = {const_cast<char*>(server.c_str()), nullptr};
  pid_t pid = 0;
  if (posix_spawn(&pid, server.c_str(), &actions, nullptr, argv, environ) != 0) {
    std::fprintf(stderr, "fuzz_gltf: cannot start %s\n", server.c_str());
    _exit(3);
  }
  posix_spawn_file_actions_destroy(&actions);
  close(requests[0]);
  close(answers[1]);
  to_server = requests[1];
  from_server = answers[0];
  dama::io::set_assimp_probe(ask_the_probe_server);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  start_the_probe_server();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "subject.glb", [](const auto& path) {
    dama::importer::merge_parts(dama::importer::read_subject_mesh(path));
  });
}

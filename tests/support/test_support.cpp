#include "support/test_support.h"

#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <fstream>

#include "dama/core/error.h"

namespace fs = std::filesystem;

namespace dama::test {

TempDir::TempDir(const std::string& tag) {
  static std::atomic<int> counter{0};
  path_ = fs::temp_directory_path() /
          (tag + "_" + std::to_string(getpid()) + "_" + std::to_string(counter++));
  fs::remove_all(path_);
  fs::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string dama_binary() {
  const fs::path self = fs::read_symlink("/proc/self/exe");
  return fs::weakly_canonical(self.parent_path() / DAMA_FROM_TESTS).string();
}

int run_python(const std::string& script, std::string* output) {
  TempDir dir("dama_py");
  const fs::path file = dir / "script.py";
  write_bytes(file, script);
  const std::string cmd = std::string(DAMA_TEST_PYTHON) + " " + file.string() + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf{};
  std::string text;
  size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) text.append(buf.data(), n);
  const int status = pclose(pipe);
  if (output) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void write_bytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace dama::test

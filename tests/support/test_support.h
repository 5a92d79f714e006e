#pragma once
// Helpers shared by the tests: fresh temporary folders, running real numpy, error checks.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace dama::test {

// A new empty folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "dama_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Runs `script` with Debian's /usr/bin/python3 (the one with python3-numpy); returns its exit
// status, with its stdout+stderr in *output when given.
int run_python(const std::string& script, std::string* output = nullptr);

// The dama executable of this build (beside the test executables' folder), as an absolute path.
std::string dama_binary();

// Writes a binary file verbatim (for corrupt-input fixtures).
void write_bytes(const std::filesystem::path& path, const std::string& bytes);

}  // namespace dama::test

// Expects `statement` to throw dama::Error whose message contains `needle` (e.g. the file name).
#define EXPECT_DAMA_ERROR(statement, needle)                                   \
  do {                                                                         \
    try {                                                                      \
      statement;                                                               \
      ADD_FAILURE() << "expected dama::Error containing '" << (needle) << "'"; \
    } catch (const dama::Error& e) {                                           \
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)         \
          << "error message '" << e.what() << "' lacks '" << (needle) << "'";  \
    }                                                                          \
  } while (0)

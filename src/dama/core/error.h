#pragma once
// dama::Error: bad input (a file, a field, a parameter) named precisely.
// The CLI prints `dama: error: <file>: <what>` and exits 2 for it; any other exception is an
// internal failure (exit 1).
#include <stdexcept>
#include <string>

namespace dama {

class Error : public std::runtime_error {
 public:
  // source: the offending file, field or option ("scene.json", "--threads", "cameras[3].K").
  Error(std::string source, std::string what);

  const std::string& source() const noexcept { return source_; }
  const std::string& detail() const noexcept { return detail_; }

 private:
  std::string source_;
  std::string detail_;
};

// Throws dama::Error(source, what) when `ok` is false.
void require(bool ok, const std::string& source, const std::string& what);

}  // namespace dama

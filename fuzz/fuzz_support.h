#pragma once
// What every libFuzzer target of fuzz/ shares: the input written to a file of the reader's kind
// (the readers take paths), and the rule under test — a reader either returns or throws
// dama::Error. Anything else (another exception, a crash, a sanitizer report, an allocation over
// libFuzzer's -malloc_limit_mb) is a finding: the exception escapes, std::terminate aborts, and
// libFuzzer keeps the input.
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "dama/core/error.h"

namespace dama::fuzz {

// A folder of this process's own under $TMPDIR (or /dev/shm, which keeps the writes in memory).
inline const std::filesystem::path& work_dir() {
  static const std::filesystem::path dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::filesystem::path base =
        tmp ? tmp : (std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : "/tmp");
    std::filesystem::path d = base / ("dama-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline void write_bytes(const std::filesystem::path& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

// Writes the input to work_dir()/name and calls read(path); a dama::Error is the expected refusal.
template <class Read>
int read_as_file(const uint8_t* data, size_t size, const std::string& name, Read&& read) {
  const std::filesystem::path path = work_dir() / name;
  write_bytes(path, data, size);
  try {
    read(path);
  } catch (const dama::Error&) {
  }
  return 0;
}

}  // namespace dama::fuzz

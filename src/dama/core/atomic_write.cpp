#include "dama/core/atomic_write.h"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "dama/core/error.h"
#include "dama/core/output_lock.h"

namespace fs = std::filesystem;

namespace dama {
namespace {

fs::path temporary_sibling(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  const std::string name = "." + path.filename().string() + ".tmp." + std::to_string(getpid()) +
                           "." + std::to_string(counter++);
  return path.parent_path() / name;
}

}  // namespace

void write_atomic(const fs::path& path, const std::function<void(const fs::path&)>& write) {
  const fs::path parent = path.parent_path();
  std::error_code ec;
  if (!parent.empty()) {
    fs::create_directories(parent, ec);
    require(!ec, parent.string(), "cannot create folder: " + ec.message());
  }
  const fs::path tmp = temporary_sibling(path);
  try {
    write(tmp);
    fs::rename(tmp, path, ec);
    require(!ec, path.string(), "cannot move finished file into place: " + ec.message());
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
}

void write_folder_atomic(const fs::path& dir, bool overwrite,
                         const std::function<void(const fs::path&)>& write) {
  const OutputLock lock(dir);
  std::error_code ec;
  const bool exists = fs::exists(dir, ec);
  require(!exists || fs::is_directory(dir, ec), dir.string(), "exists and is not a folder");
  require(overwrite || !exists || fs::is_empty(dir, ec), dir.string(),
          "exists already; choose another --out or pass --overwrite");
  const fs::path parent = dir.parent_path();
  if (!parent.empty()) {
    fs::create_directories(parent, ec);
    require(!ec, parent.string(), "cannot create folder: " + ec.message());
  }
  const fs::path tmp = temporary_sibling(dir);
  try {
    fs::create_directory(tmp);
    write(tmp);
    if (fs::exists(dir)) {
      const fs::path old = temporary_sibling(dir);
      fs::rename(dir, old);
      fs::rename(tmp, dir);
      fs::remove_all(old, ec);
    } else {
      fs::rename(tmp, dir);
    }
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

void write_file_atomic(const fs::path& path, const std::string& bytes) {
  write_atomic(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    require(out.good(), path.string(),
            std::string("cannot open for writing: ") + std::strerror(errno));
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    require(!out.fail(), path.string(), "write failed (disk full?)");
  });
}

std::string read_file(const fs::path& path) {
  std::error_code ec;
  require(fs::exists(path, ec), path.string(), "file not found");
  require(!fs::is_directory(path, ec), path.string(), "is a folder, expected a file");
  std::ifstream in(path, std::ios::binary);
  require(in.good(), path.string(), std::string("cannot open: ") + std::strerror(errno));
  std::ostringstream buf;
  buf << in.rdbuf();
  require(!in.bad(), path.string(), "read failed");
  return buf.str();
}

}  // namespace dama

#include "dama/core/atomic_write.h"

#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "dama/core/error.h"
#include "dama/core/output_lock.h"

namespace fs = std::filesystem;

namespace dama {
namespace {

std::string temporary_prefix(const fs::path& path) {
  return "." + path.filename().string() + ".tmp.";
}

fs::path temporary_sibling(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  return path.parent_path() /
         (temporary_prefix(path) + std::to_string(getpid()) + "." + std::to_string(counter++));
}

// Whether `name` is a temporary `.<name>.tmp.<pid>.<k>` of a writer that died (kill -9, power
// loss): its process no longer exists. `prefix`: the `.<name>.tmp.` part, or empty for any name.
bool is_stale_temporary(const std::string& name, const std::string& prefix) {
  std::size_t at = 0;
  if (!prefix.empty()) {
    if (name.compare(0, prefix.size(), prefix) != 0) return false;
    at = prefix.size();
  } else {
    const std::size_t tmp = name.rfind(".tmp.");
    if (name.empty() || name[0] != '.' || tmp == std::string::npos || tmp == 0) return false;
    at = tmp + 5;
  }
  char* end = nullptr;
  const long pid = std::strtol(name.c_str() + at, &end, 10);
  if (pid <= 0 || *end != '.' || pid == getpid()) return false;
  return kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

// Called with dir's OutputLock held, so no live writer of `dir` is still filling one.
void remove_stale_temporaries(const fs::path& dir) {
  const std::string prefix = temporary_prefix(dir);
  const fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(parent, ec)) {
    if (is_stale_temporary(entry.path().filename().string(), prefix)) {
      fs::remove_all(entry.path(), ec);
    }
  }
}

// Puts the finished folder `tmp` at `dir`, replacing an existing `dir` in one step where the
// file system can swap two names atomically (a reader, or a kill -9, sees the old or the new
// folder, never neither); elsewhere by two renames.
void move_folder_into_place(const fs::path& tmp, const fs::path& dir) {
  if (!fs::exists(dir)) {
    fs::rename(tmp, dir);
    return;
  }
  if (renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, dir.c_str(), RENAME_EXCHANGE) == 0) {
    std::error_code ec;
    fs::remove_all(tmp, ec);  // now the old folder
    return;
  }
  const fs::path old = temporary_sibling(dir);
  fs::rename(dir, old);
  fs::rename(tmp, dir);
  std::error_code ec;
  fs::remove_all(old, ec);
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
  remove_stale_temporaries(dir);
  const fs::path tmp = temporary_sibling(dir);
  try {
    fs::create_directory(tmp);
    write(tmp);
    move_folder_into_place(tmp, dir);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

void remove_stale_temporaries_in(const fs::path& folder) {
  std::error_code ec;
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(folder, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (is_stale_temporary(it->path().filename().string(), "")) {
      stale.push_back(it->path());
      it.disable_recursion_pending();
    }
  }
  for (const auto& p : stale) fs::remove_all(p, ec);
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

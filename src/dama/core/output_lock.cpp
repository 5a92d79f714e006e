#include "dama/core/output_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "dama/core/error.h"

namespace fs = std::filesystem;

namespace dama {
namespace {

std::string read_holder(int fd) {
  char buf[32] = {};
  const ssize_t n = pread(fd, buf, sizeof(buf) - 1, 0);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string("unknown");
}

// True when `fd` is still the file at `path` (a releasing writer may have unlinked it between
// our open and our flock; then the lock we hold guards nothing).
bool still_linked(int fd, const fs::path& path) {
  struct stat held = {};
  struct stat named = {};
  return fstat(fd, &held) == 0 && stat(path.c_str(), &named) == 0 && held.st_ino == named.st_ino &&
         held.st_dev == named.st_dev;
}

}  // namespace

fs::path OutputLock::path_for(const fs::path& dir) {
  const fs::path clean = dir.lexically_normal();
  const fs::path name =
      clean.filename().empty() ? clean.parent_path().filename() : clean.filename();
  const fs::path parent =
      clean.filename().empty() ? clean.parent_path().parent_path() : clean.parent_path();
  return parent / ("." + name.string() + ".lock");
}

OutputLock::OutputLock(const fs::path& dir) : path_(path_for(dir)) {
  std::error_code ec;
  if (!path_.parent_path().empty()) {
    fs::create_directories(path_.parent_path(), ec);
    require(!ec, path_.parent_path().string(), "cannot create folder: " + ec.message());
  }
  for (;;) {
    fd_ = open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    require(fd_ >= 0, path_.string(),
            std::string("cannot open lock file: ") + std::strerror(errno));
    if (flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      const std::string holder = read_holder(fd_);
      close(fd_);
      fd_ = -1;
      require(err != EWOULDBLOCK, dir.string(),
              "another dama command (process " + holder +
                  ") is writing this folder; wait for it to finish or choose another --out");
      throw Error(path_.string(), std::string("cannot lock: ") + std::strerror(err));
    }
    if (still_linked(fd_, path_)) break;
    close(fd_);  // lost a race with a releasing writer: take the new file
  }
  // The holder's id only makes a refusal clearer; the lock holds without it.
  const std::string pid = std::to_string(getpid());
  const bool noted = ftruncate(fd_, 0) == 0 && pwrite(fd_, pid.data(), pid.size(), 0) > 0;
  static_cast<void>(noted);
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  unlink(path_.c_str());  // while still held: a waiting writer then re-opens a fresh file
  close(fd_);
}

}  // namespace dama

#pragma once
// One writer per output folder: a command that writes a folder holds an exclusive lock on
// `.<name>.lock` beside it, so a second command aimed at the same folder is refused instead of
// mixing its files in. The lock is the kernel's (flock): it dies with its process, so a run killed
// with kill -9 leaves no stale lock behind (the file may stay; the next writer takes it over).
#include <filesystem>

namespace dama {

class OutputLock {
 public:
  // Takes the lock of `dir` (which need not exist yet; its parent folder is created). Throws
  // dama::Error naming `dir` and the holder's process id when another process holds it.
  explicit OutputLock(const std::filesystem::path& dir);
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

  // The lock file of `dir`.
  static std::filesystem::path path_for(const std::filesystem::path& dir);

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

}  // namespace dama

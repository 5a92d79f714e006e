#pragma once
// Atomic file output: every writer in dama writes to a temporary name in the destination's
// folder and renames it into place, so a reader never sees a half-written file and an
// interrupted run never destroys the previous version.
#include <filesystem>
#include <functional>
#include <string>

namespace dama {

// Calls write(tmp_path) and renames tmp_path to `path` if it returns normally. The parent folder
// is created when missing. On any exception the temporary file is removed and the exception
// propagates; `path` is then untouched.
void write_atomic(const std::filesystem::path& path,
                  const std::function<void(const std::filesystem::path& tmp_path)>& write);

// Convenience: the whole file content at once.
void write_file_atomic(const std::filesystem::path& path, const std::string& bytes);

// Reads a whole file; throws dama::Error naming the file when it is missing or unreadable.
std::string read_file(const std::filesystem::path& path);

}  // namespace dama

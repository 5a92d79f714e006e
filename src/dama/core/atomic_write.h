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

// A whole folder: calls write(tmp_dir) on a new, empty temporary folder beside `dir`, then moves
// it into place. An existing `dir` that is not empty is refused (dama::Error naming it) unless
// `overwrite`, and is then replaced only once the new folder is complete (in one atomic swap
// where the file system allows). On any exception the temporary folder is removed and `dir` is
// untouched; temporaries of `dir` left by writers that died are removed first. Holds `dir`'s
// OutputLock throughout, so a second writer of the same folder is refused.
void write_folder_atomic(const std::filesystem::path& dir, bool overwrite,
                         const std::function<void(const std::filesystem::path& tmp_dir)>& write);

// Removes, anywhere under `folder`, the temporary files and folders of writers that died
// (`.<name>.tmp.<pid>.<k>` whose process is gone): what a resumed run calls first.
void remove_stale_temporaries_in(const std::filesystem::path& folder);

// Convenience: the whole file content at once.
void write_file_atomic(const std::filesystem::path& path, const std::string& bytes);

// Reads a whole file; throws dama::Error naming the file when it is missing or unreadable.
std::string read_file(const std::filesystem::path& path);

}  // namespace dama

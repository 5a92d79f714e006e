#include "dama/core/paths.h"

#include <algorithm>

#include "dama/core/error.h"

namespace dama {

namespace fs = std::filesystem;

fs::path path_inside(const fs::path& root, const std::string& relative, const std::string& source) {
  const fs::path rel(relative);
  const bool climbs =
      std::any_of(rel.begin(), rel.end(), [](const fs::path& c) { return c == ".."; });
  require(
      !relative.empty() && rel.is_relative() && !climbs, source,
      "'" + relative + "' must be a path inside " + root.string() + " (relative, without '..')");
  const fs::path path = root / rel;
  std::error_code ec;
  if (fs::exists(path, ec)) {
    const fs::path real_root = fs::canonical(root, ec);
    const fs::path real = fs::canonical(path, ec);
    const auto [end, _] =
        std::mismatch(real_root.begin(), real_root.end(), real.begin(), real.end());
    require(!ec && end == real_root.end(), source,
            "'" + relative + "' leads outside " + root.string() + " (through a symbolic link)");
  }
  return path;
}

}  // namespace dama

#pragma once
// Paths that a file (scene.json, avatar.json) names relative to its own folder: they must stay
// inside it, so that a dataset or avatar cannot make dama read elsewhere.
#include <filesystem>
#include <string>

namespace dama {

// root / relative, after checking that `relative` is a relative path without '..' components
// and, when the file exists, that it does not lead outside `root` through a symbolic link.
// Throws dama::Error(source, ...) otherwise; `source` names the field ("scene.json:
// cameras[2].image").
std::filesystem::path path_inside(const std::filesystem::path& root, const std::string& relative,
                                  const std::string& source);

}  // namespace dama

#pragma once
// Which of assimp's importers may read a file: those that list its extension, no other. When the
// importers of a file's extension refuse it, assimp tries every other importer's signature on it:
// a broken .glb was read as OpenGEX, whose parser then read past the end of its buffer (found by
// fuzzing). Header-only, so that the glTF fuzz target's probe server (no dama libraries) reads
// files exactly as dama does.
#include <assimp/BaseImporter.h>
#include <assimp/importerdesc.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cctype>
#include <cstddef>
#include <sstream>
#include <string>

namespace dama::io {

// `path`'s extension as assimp lists them: lower case, without the dot ("" when it has none).
inline std::string assimp_extension(const std::string& path) {
  const std::size_t dot = path.find_last_of('.');
  const std::size_t slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// Whether assimp's space-separated `extensions` ("gltf glb") hold `extension`.
inline bool lists_extension(const char* extensions, const std::string& extension) {
  std::istringstream words(extensions ? extensions : "");
  for (std::string word; words >> word;) {
    if (word == extension) return true;
  }
  return false;
}

// Removes (and deletes: assimp's UnregisterLoader does not) every importer of `importer` that
// does not list `extension`; returns how many are left.
inline std::size_t keep_importers_of(Assimp::Importer& importer, const std::string& extension) {
  for (std::size_t i = importer.GetImporterCount(); i-- > 0;) {
    const aiImporterDesc* info = importer.GetImporterInfo(i);
    if (!extension.empty() && info && lists_extension(info->mFileExtensions, extension)) continue;
    Assimp::BaseImporter* other = importer.GetImporter(i);
    if (importer.UnregisterLoader(other) == aiReturn_SUCCESS) delete other;
  }
  return importer.GetImporterCount();
}

}  // namespace dama::io

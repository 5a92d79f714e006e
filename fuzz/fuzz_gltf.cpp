// `dama import`'s mesh reader (assimp) on binary glTF: parts, materials, embedded textures.
#include "dama/importer/subject_mesh.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "subject.glb", [](const auto& path) {
    dama::importer::merge_parts(dama::importer::read_subject_mesh(path));
  });
}

// read_obj: Wavefront OBJ meshes (`dama info`, garment meshes).
#include "dama/io/mesh_io.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.obj",
                                  [](const auto& path) { dama::io::read_obj(path); });
}

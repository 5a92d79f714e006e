// read_ply_mesh (ground-truth meshes and sample clouds, `dama info`), ASCII and binary PLY.
#include "dama/io/mesh_io.h"
#include "dama/io/ply.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.ply", [](const auto& path) {
    dama::io::read_ply_header(path);
    dama::io::read_ply_mesh(path);
  });
}

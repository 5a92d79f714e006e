// read_splat_ply: the 3D Gaussian Splatting PLY layout that the avatars export.
#include "dama/io/splat_ply.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.ply",
                                  [](const auto& path) { dama::io::read_splat_ply(path); });
}

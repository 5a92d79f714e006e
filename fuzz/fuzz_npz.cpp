// read_npz and inspect_npz (every array an .npz may hold: body parameters, layers, motions).
#include "dama/io/npz.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.npz", [](const auto& path) {
    dama::io::inspect_npz(path);
    dama::io::read_npz(path);
  });
}

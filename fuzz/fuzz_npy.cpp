// read_npy and inspect_npy (a single .npy array: ground-truth labels, `dama info`).
#include "dama/io/npz.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.npy", [](const auto& path) {
    dama::io::inspect_npy(path);
    dama::io::read_npy(path);
  });
}

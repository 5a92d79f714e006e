// read_dataset on a fuzzed scene.json beside the images, masks and body of a small valid dataset
// (its folder given in DAMA_FUZZ_DATASET, copied once per process): cameras, splits, paths.
#include <cstdio>
#include <cstdlib>

#include "dama/io/dataset.h"
#include "fuzz_support.h"

namespace {

const std::filesystem::path& dataset_copy() {
  static const std::filesystem::path dir = [] {
    const char* given = std::getenv("DAMA_FUZZ_DATASET");
    if (!given || !std::filesystem::is_directory(given)) {
      std::fprintf(stderr, "fuzz_dataset: set DAMA_FUZZ_DATASET to a dataset folder\n");
      std::abort();
    }
    const std::filesystem::path d = dama::fuzz::work_dir() / "data";
    std::filesystem::remove_all(d);
    std::filesystem::copy(given, d, std::filesystem::copy_options::recursive);
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::filesystem::path& dir = dataset_copy();
  dama::fuzz::write_bytes(dir / "scene.json", data, size);
  try {
    dama::io::read_dataset(dir);
  } catch (const dama::Error&) {
  }
  return 0;
}

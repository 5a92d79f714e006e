// AMASS / SMPL-X motion files (.npz): `dama animate --motion`, `dama body --motion`.
#include "dama/body/motion.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "motion.npz",
                                  [](const auto& path) { dama::body::read_amass_motion(path); });
}

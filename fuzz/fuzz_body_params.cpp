// Body parameters: body.npz as the datasets and avatars store it, and the same fields as JSON
// (the input is tried as both).
#include "dama/body/body_params.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  dama::fuzz::read_as_file(data, size, "body.npz",
                           [](const auto& path) { dama::body::read_body_params(path); });
  return dama::fuzz::read_as_file(data, size, "body.json",
                                  [](const auto& path) { dama::body::read_body_params(path); });
}

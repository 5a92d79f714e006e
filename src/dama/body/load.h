#pragma once
// Choosing a body model by name, as scene.json and the CLI do: "builtin" (default) or "smplx".
#include <filesystem>
#include <string>

#include "dama/body/body_model.h"
#include "dama/body/builtin.h"
#include "dama/body/smplx.h"

namespace dama::body {

struct BodySpec {
  std::string model = "builtin";     // builtin | smplx
  std::filesystem::path model_path;  // SMPL-X file or folder (smplx only)
  SmplxOptions smplx;                // gender, coefficient counts, flat_hand_mean
  BuiltinOptions builtin;            // face count
  int subdivide = 0;                 // midpoint subdivision levels applied after loading
};

// Throws dama::Error("model", ...) for an unknown model name, and the SMPL-X loader's errors
// (which say where SMPL-X comes from) for a missing file.
BodyModel load_body_model(const BodySpec& spec);

}  // namespace dama::body

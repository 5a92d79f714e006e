#pragma once
// SMPL-X model files (SMPLX_{NEUTRAL,MALE,FEMALE}.npz, v1.1 with 400 shape directions or v1.0
// with 20), posed exactly as the reference implementation (REFERENCE.md §D).
#include <filesystem>
#include <string>

#include "dama/body/body_model.h"

namespace dama::body {

struct SmplxOptions {
  std::string gender = "neutral";  // neutral | male | female (selects the file in a folder)
  int64_t num_betas = 16;          // shape coefficients used (clamped to the file's 300 or 10)
  int64_t num_expression = 10;     // expression coefficients used (clamped to 100 or 10)
  bool flat_hand_mean = false;     // true: hand poses are relative to a flat hand
  bool pose_correctives = true;    // use posedirs
};

// `path` is an .npz file, or a folder holding SMPLX_<GENDER>.npz directly or under smplx/.
// A missing file is a dama::Error naming the paths tried and where SMPL-X comes from.
std::filesystem::path find_smplx_file(const std::filesystem::path& path, const std::string& gender);
BodyModel load_smplx(const std::filesystem::path& path, const SmplxOptions& options = {});

}  // namespace dama::body

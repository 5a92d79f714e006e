#pragma once
// Motion sequences in AMASS's npz layout (REFERENCE.md §D): SMPL-X (`poses` (T,165)) and
// SMPL+H (`poses` (T,156): global, 21 body joints, 2×15 hand joints; jaw and eyes become zero).
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>

#include "dama/body/body_params.h"

namespace dama::body {

struct Motion {
  at::Tensor poses;  // (T,165) float32 axis-angle, SMPL-X joint order
  at::Tensor trans;  // (T,3) float32
  at::Tensor betas;  // (S) float32
  double fps = 30.0;
  std::string gender = "neutral";
  std::string source_layout;  // "smplx" or "smplh": what the file held
  std::string source;         // the file it came from

  int64_t num_frames() const { return poses.size(0); }
  double duration() const { return num_frames() > 1 ? (num_frames() - 1) / fps : 0.0; }
  // Frame t as body parameters (hands axis-angle). Throws dama::Error when out of range.
  BodyParams frame(int64_t t) const;
};

// Reads `poses`, `trans` (zeros when absent), `betas` (zeros when absent), the frame rate from
// `mocap_frame_rate` or `mocap_framerate` (error when both are missing) and `gender`.
Motion read_amass_motion(const std::filesystem::path& path);

// Resamples to `fps` frames per second over the same duration: frame k at time k / fps,
// rotations by per-joint quaternion slerp between the neighbouring source frames, translation
// linearly. Shape, gender and layout are kept.
Motion resample_motion(const Motion& motion, double fps);

}  // namespace dama::body

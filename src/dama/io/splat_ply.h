#pragma once
// The standard 3D Gaussian Splatting PLY layout (REFERENCE.md §F), loadable by common splat
// viewers: binary little-endian, element `vertex`, float properties
//   x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3
// stored pre-activation: colour = 0.5 + 0.28209479177387814·f_dc (SH degree 0), opacity as a
// logit, scales as logs, rot_0 = w. nx ny nz hold each splat's third rotation axis (the surfel
// normal); viewers ignore them.
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>

namespace dama::io {

struct SplatCloud {
  at::Tensor means;      // (N,3) float32, world
  at::Tensor quats;      // (N,4) float32, (w,x,y,z)
  at::Tensor scales;     // (N,2) or (N,3) float32, linear (not log)
  at::Tensor opacities;  // (N) float32 in (0,1)
  at::Tensor colors;     // (N,3) float32 in [0,1] (stored as SH degree-0 f_dc)
};

// Scales (N,2) get a third scale `thickness` (metres) so that viewers draw flat discs, not
// dots. Quaternions are normalised; opacities are clamped to [1e-6, 1-1e-6] before the logit.
// Scales must be positive. Atomic.
void write_splat_ply(const std::filesystem::path& path, const SplatCloud& splats,
                     float thickness = 1e-4f);
// The same file's bytes, in memory (a server's reply); errors name `source`.
std::string splat_ply_bytes(const SplatCloud& splats, float thickness = 1e-4f,
                            const std::string& source = "splats");
// Reads the layout above (ascii or binary; extra properties such as f_rest_* are ignored).
// Returns linear scales (N,3), or (N,2) for a file without scale_2, sigmoid opacities,
// normalised quaternions and colours from f_dc (not clamped).
SplatCloud read_splat_ply(const std::filesystem::path& path);

// The SH degree-0 constant: colour = 0.5 + kShC0 · f_dc.
constexpr double kShC0 = 0.28209479177387814;

}  // namespace dama::io

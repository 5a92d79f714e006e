#pragma once
// render::rasterize: the differentiable 2DGS surfel rasterizer every stage renders through.
// Semantics (REFERENCE.md §A; the exact rules and the choices made where it is silent are in
// docs/rasterizer.md): ray–splat intersection, screen low-pass filter, 3σ footprint, α clamp 0.99,
// α < 1/255 skipped, early stop before T(1−α) < 1e-4, front-to-back order by centre depth,
// camera-facing normals. Gradients flow to means, quats, scales, opacities, features (and to the
// background when it requires grad) through one autograd function; median_depth is detached.
#include <ATen/core/Tensor.h>

#include <string>

#include "dama/geometry/camera.h"

namespace dama::render {

// All tensors on one device, one floating dtype: float32 (normal use) or float64 (the whole
// pipeline, kernels included, then runs in double; used by finite-difference tests). The device is
// the CPU, or a CUDA device in a build with the CUDA kernels (cuda_kernels_built()), where
// rasterize runs them (at most 32 feature channels there).
struct Splats {
  at::Tensor means;      // (N,3) world
  at::Tensor quats;      // (N,4) (w,x,y,z); normalised inside (the VJP goes through it)
  at::Tensor scales;     // (N,2) linear s_u, s_v
  at::Tensor opacities;  // (N) in [0,1]
  at::Tensor features;   // (N,C), C ≥ 1: RGB, label probabilities, indicator channels...
};

// σ² (px²) of the anti-aliasing factor: three times the low-pass filter's 1/8, measured on the
// synthetic subjects (docs/rasterizer.md).
constexpr double kAntialiasVariance = 3.0 / 8;

struct RasterSettings {
  at::Tensor background;     // (C), or undefined = zeros
  float near_plane = 0.01f;  // splats whose centre depth is outside [near, far] are culled
  float far_plane = 1e4f;
  int tile_size = 16;  // 1..64; the image does not depend on it
  // Anti-aliased (dama's default): each opacity is scaled by antialiasing_factor(), so that the
  // low-pass filter does not enlarge the coverage of sub-pixel and edge-on splats (which widens
  // every silhouette); false: the classic 2DGS rule. Differentiable through the factor.
  bool antialiased = true;
  double antialias_variance = kAntialiasVariance;  // σ² of the factor, px²
};

// The factor |det J| / sqrt(det(J Jᵀ + σ² I)) per splat, J the (2,2) Jacobian of the splat's
// (u,v) → pixel map at its centre (mip-splatting's 3D filter, for surfels): 1 for splats much
// larger than a pixel, → 0 edge-on. means (N,3), quats (N,4), scales (N,2) → (N), in their
// dtype; differentiable. variance: σ² in px² (docs/rasterizer.md: why not the low-pass filter's
// own 1/8). rasterize() does not call it: its kernels compute and differentiate the same factor
// themselves (render/cpu/splat_math.h); this libtorch form is their reference.
at::Tensor antialiasing_factor(const at::Tensor& means, const at::Tensor& quats,
                               const at::Tensor& scales, const geometry::Camera& camera,
                               double near_plane, double variance = kAntialiasVariance);

struct RenderResult {
  at::Tensor features;      // (H,W,C) Σ w c + T_final · background
  at::Tensor alpha;         // (H,W,1) 1 − T_final
  at::Tensor depth;         // (H,W,1) expected depth Σ w z / alpha, 0 where alpha = 0
  at::Tensor median_depth;  // (H,W,1) z of the last contributor with T > 0.5, 0 if none; detached
  at::Tensor normals;       // (H,W,3) world frame, Σ w n with n facing the camera (not normalised)
};

RenderResult rasterize(const Splats& splats, const geometry::Camera& camera,
                       const RasterSettings& settings = {});

// What one rasterize() call does (benchmarks, logs).
struct RasterStats {
  int64_t visible_splats = 0;  // splats that survived culling
  int64_t tile_entries = 0;    // (tile, splat) pairs after binning
  int64_t evaluations = 0;     // forward ray–splat evaluations (pixel × splat pairs tried)
};

// Runs the forward pass without autograd and reports its statistics.
RasterStats raster_stats(const Splats& splats, const geometry::Camera& camera,
                         const RasterSettings& settings = {});

// Whether this build has the CUDA kernels (built where CMake found nvcc; docs/rasterizer.md).
// Creating CUDA tensors also needs a CUDA libtorch.
bool cuda_kernels_built();

// The device a command computes on, from its --device value (named `source` in errors): "cpu",
// "cuda" (the first CUDA device), "cuda:N", or "auto" (the first CUDA device where this build
// renders on it and libtorch sees one, else the CPU). Throws dama::Error for any other name and
// for a CUDA device this build or this libtorch cannot use, saying which of the two it lacks.
at::Device select_device(const std::string& name, const std::string& source = "--device");

// Checks shapes, dtypes, devices and the background; throws dama::Error naming the offending
// field ("splats.means", "settings.background", ...). Returns C.
int64_t validate_splats(const Splats& splats, const RasterSettings& settings);

}  // namespace dama::render

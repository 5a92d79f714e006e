#pragma once
// The anchored-to-world map (model/anchored.h: means, rotations, surface points) as one autograd
// function over the per-Gaussian kernels of model/kernels/anchor_math.h, on the CPU or, in a build
// with the CUDA kernels, a CUDA device: two launches per map (forward, backward) where the same
// map in libtorch ops takes about a hundred. model::to_world, means and surface_points call it
// whenever fusable() says so; the libtorch composition (model::to_world_ops, ...) stays the
// reference and the path for surfaces that need gradients.
#include <ATen/ATen.h>

#include <array>

#include "dama/model/anchored.h"

namespace dama::model {

// Positive or signed means, their tensors defined, one dtype (float32 or float64) and device (the
// CPU, or CUDA in a build with the kernels); no surface tensor and no δ_base requiring gradients.
bool fusable(const AnchoredGaussians& g, const AnchorSurface& s);

// lifted: {means (N,3), quats (N,4)}; else {surface points Σ b v (N,3), undefined}. Gradients
// reach g.bary_logits, g.offset_raw and g.rot_rel. Needs fusable(g, s).
std::array<at::Tensor, 2> fused_anchor(const AnchoredGaussians& g, const AnchorSurface& s,
                                       bool lifted);

}  // namespace dama::model

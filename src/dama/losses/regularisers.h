#pragma once
// Per-splat regularisers in plain differentiable libtorch ops.
#include <ATen/core/Tensor.h>

namespace dama::losses {

// PhysGaussian anisotropy loss L_a = mean_p [max(max(s_p) / min(s_p), r) − r] over splats p.
// scales: (N,K) positive, K ≥ 1 (surfels: the two in-plane scales s_u, s_v); r: ratio allowed
// without penalty. Scalar; 0 for N = 0.
at::Tensor anisotropy_loss(const at::Tensor& scales, double max_ratio = 3.0);

}  // namespace dama::losses

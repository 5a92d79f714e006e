#pragma once
// Lengths and unit vectors of short rows (the last dimension holds 2–4 components), as
// elementwise libtorch ops: libtorch's reduction kernels (norm, sum over the last dimension) take
// several times longer on such rows, forward and backward, and these run on every splat in every
// optimisation step.
#include <ATen/core/Tensor.h>

namespace dama::geometry {

// v (...,D) → Σ_d v_d², (...) or (...,1) with keepdim.
at::Tensor squared_lengths(const at::Tensor& v, bool keepdim = false);

// v (...,D) → v / max(|v|, eps), (...,D); differentiable, finite gradients at zero length.
at::Tensor unit_vectors(const at::Tensor& v, double eps);

}  // namespace dama::geometry

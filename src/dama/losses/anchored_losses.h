#pragma once
// The regularisers DAMA adds for anchored Gaussians (supplementary §A, REFERENCE.md §C, §G).
// Plain differentiable libtorch ops; every loss returns a 0-d tensor.
#include <ATen/core/Tensor.h>

namespace dama::losses {

// L_s = mean |s − s_ref|₁: surfel scales stay near the body Gaussians' scales.
// log_scale: (N,2); reference: (N,2) linear scales.
at::Tensor scale_prior(const at::Tensor& log_scale, const at::Tensor& reference);

// L_ℓ = mean_i mean_{j∈N(i)} KL(p_i ‖ p_j), p = softmax(logits).
// logits: (N,K); neighbours: (N,k) int64 indices into the same N.
at::Tensor label_smoothness(const at::Tensor& logits, const at::Tensor& neighbours);

// L_d = mean ‖μ_i − c_i‖₂ in the canonical pose. means, centres: (N,3).
at::Tensor canonical_distance(const at::Tensor& means, const at::Tensor& centres);

// L_r = mean (1 − ⟨q_i, q_face_i⟩) = mean (1 − w(normalize(q_rel))). rot_rel: (N,4).
at::Tensor rotation_prior(const at::Tensor& rot_rel);

// Garments (the authors' choice): mean |s − thickness| over both surfel axes. log_scale: (N,2).
at::Tensor thin_scale(const at::Tensor& log_scale, double thickness);
// Its one-sided form: mean max(0, s − thickness); smaller surfels cost nothing. log_scale: (N,2).
at::Tensor thin_scale_cap(const at::Tensor& log_scale, double thickness);

}  // namespace dama::losses

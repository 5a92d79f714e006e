#pragma once
// Rotations as batched libtorch ops (differentiable; any leading batch shape "..."):
// axis-angle (Rodrigues) vectors, 3x3 matrices and unit quaternions (w, x, y, z).
// Quaternion products are Hamilton products: (a ⊗ b) rotates by b first, then by a.
#include <ATen/core/Tensor.h>

namespace dama::geometry {

// (...,3) axis-angle → (...,3,3). Stable at zero angle (Taylor series), finite gradients there.
at::Tensor axis_angle_to_matrix(const at::Tensor& axis_angle);
// (...,3,3) rotation → (...,3) axis-angle with angle in [0, π].
at::Tensor matrix_to_axis_angle(const at::Tensor& matrix);

// (...,4) → (...,3,3); the quaternion need not be normalised (it is normalised first).
at::Tensor quat_to_matrix(const at::Tensor& quat);
// (...,3,3) → (...,4) unit quaternion with w ≥ 0 (Shepperd's branch-free-by-masks method).
at::Tensor matrix_to_quat(const at::Tensor& matrix);

// (...,3) → (...,4) and back (angle in [0, π], w ≥ 0 is chosen first).
at::Tensor axis_angle_to_quat(const at::Tensor& axis_angle);
at::Tensor quat_to_axis_angle(const at::Tensor& quat);

// Hamilton product a ⊗ b, (...,4) x (...,4) → (...,4) (broadcasting).
at::Tensor quat_multiply(const at::Tensor& a, const at::Tensor& b);
// (...,4): conjugate (the inverse of a unit quaternion); normalise (safe at zero length).
at::Tensor quat_conjugate(const at::Tensor& q);
at::Tensor quat_normalize(const at::Tensor& q);
// Rotates vectors: q (...,4) applied to v (...,3) → (...,3) (broadcasting).
at::Tensor quat_rotate(const at::Tensor& q, const at::Tensor& v);
// Spherical linear interpolation between unit quaternions a and b (...,4) at t in [0,1]
// (a tensor broadcastable to (...,1) or a scalar), along the shorter arc.
at::Tensor quat_slerp(const at::Tensor& a, const at::Tensor& b, const at::Tensor& t);

// Builds (...,4,4) rigid transforms from rotations (...,3,3) and translations (...,3).
at::Tensor make_rigid(const at::Tensor& rotation, const at::Tensor& translation);

}  // namespace dama::geometry

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "dama/geometry/rotation.h"

using namespace dama::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Rodrigues' formula written out with a unit axis (independent of the library's series form).
at::Tensor rodrigues_reference(const at::Tensor& aa) {
  const double x = aa[0].item<double>(), y = aa[1].item<double>(), z = aa[2].item<double>();
  const double theta = std::sqrt(x * x + y * y + z * z);
  at::Tensor r = at::eye(3, at::kDouble);
  if (theta == 0) return r;
  const double kx = x / theta, ky = y / theta, kz = z / theta;
  const double c = std::cos(theta), s = std::sin(theta), C = 1 - c;
  const double m[9] = {c + kx * kx * C,      kx * ky * C - kz * s, kx * kz * C + ky * s,
                       ky * kx * C + kz * s, c + ky * ky * C,      ky * kz * C - kx * s,
                       kz * kx * C - ky * s, kz * ky * C + kx * s, c + kz * kz * C};
  return at::tensor(std::vector<double>(m, m + 9), at::kDouble).view({3, 3});
}

}  // namespace

TEST(Rotation, AxisAngleMatchesRodriguesFormula) {
  at::manual_seed(3);
  const at::Tensor aa = at::randn({50, 3}, at::kDouble) * 1.5;
  const at::Tensor R = axis_angle_to_matrix(aa);
  for (int64_t i = 0; i < aa.size(0); ++i) {
    EXPECT_TRUE(at::allclose(R[i], rodrigues_reference(aa[i]), 1e-12, 1e-12)) << i;
  }
  // Orthonormal with determinant +1.
  const at::Tensor rtr = at::matmul(R.transpose(-1, -2), R);
  EXPECT_TRUE(at::allclose(rtr, at::eye(3, at::kDouble).expand_as(rtr), 1e-12, 1e-12));
  EXPECT_TRUE(at::allclose(at::linalg_det(R), at::ones({50}, at::kDouble), 1e-12, 1e-12));
}

TEST(Rotation, ZeroAndTinyAnglesAreStableWithFiniteGradients) {
  const at::Tensor zero = at::zeros({3}, at::kDouble);
  EXPECT_TRUE(at::allclose(axis_angle_to_matrix(zero), at::eye(3, at::kDouble)));
  const at::Tensor tiny = at::tensor({1e-5, -2e-5, 3e-6}, at::kDouble);
  EXPECT_TRUE(at::allclose(axis_angle_to_matrix(tiny), rodrigues_reference(tiny), 1e-14, 1e-14));
  torch::Tensor x = torch::zeros({3}, torch::dtype(torch::kFloat).requires_grad(true));
  axis_angle_to_matrix(x).select(-1, 0).sum().backward();
  EXPECT_TRUE(torch::isfinite(x.grad()).all().item<bool>());
  // d R / d r at zero is the cross-product matrix: d(R e_x)/d r_z = e_y.
  torch::Tensor y = torch::zeros({3}, torch::dtype(torch::kDouble).requires_grad(true));
  axis_angle_to_matrix(y)[1][0].backward();
  EXPECT_NEAR(y.grad()[2].item<double>(), 1.0, 1e-12);
}

TEST(Rotation, MatrixAxisAngleRoundTrip) {
  at::manual_seed(5);
  at::Tensor dir = at::randn({64, 3}, at::kDouble);
  dir = dir / dir.norm(2, -1, true);
  const at::Tensor angle = at::linspace(0.0, kPi - 1e-3, 64, at::kDouble).unsqueeze(1);
  const at::Tensor aa = dir * angle;
  const at::Tensor back = matrix_to_axis_angle(axis_angle_to_matrix(aa));
  EXPECT_TRUE(at::allclose(back, aa, 1e-8, 1e-8));
  // Near π the axis-angle is ambiguous in sign, but the rotation must come back.
  const at::Tensor near_pi = dir * (kPi - 1e-7);
  EXPECT_TRUE(
      at::allclose(axis_angle_to_matrix(matrix_to_axis_angle(axis_angle_to_matrix(near_pi))),
                   axis_angle_to_matrix(near_pi), 1e-7, 1e-7));
}

TEST(Rotation, QuaternionConventionsAreHamiltonWxyz) {
  const at::Tensor i = at::tensor({0.0, 1.0, 0.0, 0.0}, at::kDouble);
  const at::Tensor j = at::tensor({0.0, 0.0, 1.0, 0.0}, at::kDouble);
  const at::Tensor k = at::tensor({0.0, 0.0, 0.0, 1.0}, at::kDouble);
  EXPECT_TRUE(at::allclose(quat_multiply(i, j), k));
  EXPECT_TRUE(at::allclose(quat_multiply(j, i), -k));
  // 90° about z maps x to y.
  const at::Tensor qz = axis_angle_to_quat(at::tensor({0.0, 0.0, kPi / 2}, at::kDouble));
  EXPECT_NEAR(qz[0].item<double>(), std::cos(kPi / 4), 1e-12);
  EXPECT_TRUE(at::allclose(quat_rotate(qz, at::tensor({1.0, 0.0, 0.0}, at::kDouble)),
                           at::tensor({0.0, 1.0, 0.0}, at::kDouble), 1e-12, 1e-12));
}

TEST(Rotation, QuaternionMatrixConsistency) {
  at::manual_seed(9);
  const at::Tensor a = quat_normalize(at::randn({40, 4}, at::kDouble));
  const at::Tensor b = quat_normalize(at::randn({40, 4}, at::kDouble));
  const at::Tensor Ra = quat_to_matrix(a), Rb = quat_to_matrix(b);
  // (a ⊗ b) ↔ Ra · Rb.
  EXPECT_TRUE(at::allclose(quat_to_matrix(quat_multiply(a, b)), at::matmul(Ra, Rb), 1e-12, 1e-12));
  // matrix → quaternion → matrix, and w ≥ 0.
  const at::Tensor q = matrix_to_quat(Ra);
  EXPECT_TRUE(at::allclose(quat_to_matrix(q), Ra, 1e-12, 1e-12));
  EXPECT_TRUE((q.select(-1, 0) >= 0).all().item<bool>());
  // Rotating a vector by q equals multiplying by its matrix.
  const at::Tensor v = at::randn({40, 3}, at::kDouble);
  EXPECT_TRUE(
      at::allclose(quat_rotate(a, v), at::matmul(Ra, v.unsqueeze(-1)).squeeze(-1), 1e-12, 1e-12));
  // Axis-angle → quaternion agrees with axis-angle → matrix.
  const at::Tensor aa = at::randn({40, 3}, at::kDouble);
  EXPECT_TRUE(
      at::allclose(quat_to_matrix(axis_angle_to_quat(aa)), axis_angle_to_matrix(aa), 1e-12, 1e-12));
  EXPECT_TRUE(at::allclose(quat_to_matrix(quat_multiply(a, quat_conjugate(a))),
                           at::eye(3, at::kDouble).expand({40, 3, 3}), 1e-12, 1e-12));
}

TEST(Rotation, SlerpFollowsTheGreatCircle) {
  const at::Tensor id = at::tensor({1.0, 0.0, 0.0, 0.0}, at::kDouble);
  const at::Tensor q90 = axis_angle_to_quat(at::tensor({0.0, kPi / 2, 0.0}, at::kDouble));
  const at::Tensor half = quat_slerp(id, q90, at::tensor(0.5, at::kDouble));
  EXPECT_TRUE(at::allclose(quat_to_axis_angle(half), at::tensor({0.0, kPi / 4, 0.0}, at::kDouble),
                           1e-12, 1e-12));
  EXPECT_TRUE(at::allclose(quat_slerp(id, q90, at::tensor(0.0, at::kDouble)), id, 1e-12, 1e-12));
  EXPECT_TRUE(at::allclose(quat_slerp(id, q90, at::tensor(1.0, at::kDouble)), q90, 1e-12, 1e-12));
  // The shorter arc: -q90 is the same rotation.
  const at::Tensor h2 = quat_slerp(id, -q90, at::tensor(0.5, at::kDouble));
  EXPECT_TRUE(at::allclose(quat_to_matrix(h2), quat_to_matrix(half), 1e-12, 1e-12));
  // Nearly equal inputs fall back to normalised lerp without NaN.
  const at::Tensor tiny = axis_angle_to_quat(at::tensor({1e-9, 0.0, 0.0}, at::kDouble));
  EXPECT_TRUE(at::isfinite(quat_slerp(id, tiny, at::tensor(0.3, at::kDouble))).all().item<bool>());
}

TEST(Rotation, MakeRigidBuildsHomogeneousTransforms) {
  const at::Tensor R = axis_angle_to_matrix(at::tensor({0.1, 0.2, 0.3}, at::kDouble).view({1, 3}));
  const at::Tensor t = at::tensor({1.0, 2.0, 3.0}, at::kDouble).view({1, 3});
  const at::Tensor T = make_rigid(R, t);
  ASSERT_EQ(T.sizes(), (at::IntArrayRef{1, 4, 4}));
  EXPECT_TRUE(at::allclose(T[0].narrow(0, 0, 3).narrow(1, 0, 3), R[0]));
  EXPECT_TRUE(at::allclose(T[0].narrow(0, 0, 3).select(1, 3), t[0]));
  EXPECT_TRUE(at::allclose(T[0][3], at::tensor({0.0, 0.0, 0.0, 1.0}, at::kDouble)));
}

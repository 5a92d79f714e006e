#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/geometry/small_vectors.h"

using namespace dama::geometry;

TEST(SmallVectors, MatchLibtorchNormsForEveryRowLength) {
  for (int64_t d = 2; d <= 4; ++d) {
    const at::Tensor v = at::randn({37, 5, d}, at::TensorOptions().dtype(at::kDouble));
    EXPECT_TRUE(at::allclose(squared_lengths(v), v.norm(2, -1).pow(2), 1e-13, 1e-15));
    EXPECT_EQ(squared_lengths(v, true).sizes(), (std::vector<int64_t>{37, 5, 1}));
    const at::Tensor reference = v / v.norm(2, -1, true).clamp_min(1e-12);
    EXPECT_TRUE(at::allclose(unit_vectors(v, 1e-12), reference, 1e-14, 1e-15)) << "D = " << d;
  }
}

TEST(SmallVectors, ShortRowsDivideByEpsilonAndKeepFiniteGradients) {
  at::Tensor v = at::zeros({3, 3}, at::TensorOptions().dtype(at::kDouble));
  v[1] = at::tensor({3e-9, 0.0, -4e-9}, at::kDouble);  // length 5e-9 < eps
  v[2] = at::tensor({0.3, 0.4, 1.2}, at::kDouble);
  v.requires_grad_(true);
  const at::Tensor u = unit_vectors(v, 1e-6);
  EXPECT_TRUE(at::allclose(u[1], v[1] / 1e-6));
  EXPECT_NEAR(u[2].norm().item<double>(), 1.0, 1e-15);
  u.sum().backward();
  EXPECT_TRUE(v.grad().isfinite().all().item<bool>());
  EXPECT_TRUE(at::allclose(v.grad()[0], at::full({3}, 1e6, at::kDouble)));  // d(v/eps)/dv
}

TEST(SmallVectors, GradientsMatchFiniteDifferences) {
  const at::Tensor v =
      at::randn({6, 4}, at::TensorOptions().dtype(at::kDouble)).requires_grad_(true);
  const at::Tensor w = at::randn({6, 4}, at::kDouble);
  auto loss = [&](const at::Tensor& x) {
    return (unit_vectors(x, 1e-12) * w).sum() + squared_lengths(x).sum();
  };
  loss(v).backward();
  const at::Tensor grad = v.grad().clone();
  const double h = 1e-6;
  at::NoGradGuard no_grad;
  for (int64_t i = 0; i < v.numel(); ++i) {
    at::Tensor plus = v.detach().clone(), minus = v.detach().clone();
    plus.view({-1})[i] += h;
    minus.view({-1})[i] -= h;
    const double fd = (loss(plus) - loss(minus)).item<double>() / (2 * h);
    EXPECT_NEAR(grad.view({-1})[i].item<double>(), fd, 1e-7) << "element " << i;
  }
}

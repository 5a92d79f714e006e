// The anti-aliased opacity factor: against a Jacobian measured by projecting points through the
// camera, its limits, its gradients against finite differences, and how rasterize applies it.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "dama/core/error.h"
#include "dama/geometry/camera.h"
#include "dama/geometry/rotation.h"
#include "dama/render/rasterize.h"

using at::Tensor;
using dama::geometry::Camera;
using dama::geometry::Vec3;
using dama::render::RasterSettings;
using dama::render::Splats;

namespace {

Camera test_camera(int size) {
  Camera cam = dama::geometry::look_at({0.3, -0.2, 3.0}, {0, 0, 0}, {0, 1, 0}, 50.0, size, size);
  cam.K[2] += 0.1 * size;
  cam.K[1] = 0.02 * size;  // skew, so that every K entry matters
  return cam;
}

struct Batch {
  Tensor means, quats, scales;  // float64
};

Batch random_batch(int n, double scale_lo, double scale_hi) {
  at::manual_seed(3);
  Batch b;
  b.means = (at::rand({n, 3}, at::kDouble) - 0.5) * 1.5;
  b.quats = at::randn({n, 4}, at::kDouble);
  b.scales = scale_lo + (scale_hi - scale_lo) * at::rand({n, 2}, at::kDouble);
  return b;
}

// Slow reference: the Jacobian from central differences of Camera::project along the two
// scaled tangent axes, then the factor's formula.
double reference_factor(const Batch& b, int i, const Camera& cam, double var) {
  const auto R = dama::geometry::quat_to_matrix(b.quats[i]);
  const auto axis = [&](int k) {
    const double s = b.scales[i][k].item<double>();
    return Vec3{s * R[0][k].item<double>(), s * R[1][k].item<double>(), s * R[2][k].item<double>()};
  };
  const Vec3 p{b.means[i][0].item<double>(), b.means[i][1].item<double>(),
               b.means[i][2].item<double>()};
  double J[2][2];
  constexpr double h = 1e-6;
  for (int k = 0; k < 2; ++k) {
    const Vec3 a = axis(k);
    const Vec3 plus = cam.project({p.x + h * a.x, p.y + h * a.y, p.z + h * a.z});
    const Vec3 minus = cam.project({p.x - h * a.x, p.y - h * a.y, p.z - h * a.z});
    J[0][k] = (plus.x - minus.x) / (2 * h);
    J[1][k] = (plus.y - minus.y) / (2 * h);
  }
  const double det = J[0][0] * J[1][1] - J[0][1] * J[1][0];
  const double a = J[0][0] * J[0][0] + J[0][1] * J[0][1] + var;
  const double c = J[1][0] * J[1][0] + J[1][1] * J[1][1] + var;
  const double bb = J[0][0] * J[1][0] + J[0][1] * J[1][1];
  return std::abs(det) / std::sqrt(a * c - bb * bb);
}

}  // namespace

TEST(Antialiasing, FactorMatchesTheProjectedJacobian) {
  const Camera cam = test_camera(64);
  const Batch b = random_batch(40, 0.001, 0.15);
  for (const double var : {dama::render::kAntialiasVariance, 1.0 / 8}) {
    const Tensor f = dama::render::antialiasing_factor(b.means, b.quats, b.scales, cam, 0.01, var);
    ASSERT_EQ(f.sizes(), (at::IntArrayRef{40}));
    double lo = 1, hi = 0;
    for (int i = 0; i < 40; ++i) {
      const double expected = reference_factor(b, i, cam, var);
      EXPECT_NEAR(f[i].item<double>(), expected, 1e-6 * std::max(1.0, expected))
          << "splat " << i << ", variance " << var;
      lo = std::min(lo, expected);
      hi = std::max(hi, expected);
    }
    EXPECT_LT(lo, 0.2);  // the batch spans sub-pixel to several-pixel splats
    EXPECT_GT(hi, 0.9);
  }
}

TEST(Antialiasing, LargeFaceOnSplatsKeepTheirOpacityAndEdgeOnOnesLoseIt) {
  const Camera cam = dama::geometry::look_at({0, 0, 3}, {0, 0, 0}, {0, 1, 0}, 50.0, 64, 64);
  // Identity quaternion: tangent axes x and y, facing the camera; rotated 90° about y: edge-on.
  const auto means = at::zeros({2, 3}, at::kDouble);
  const double r = std::sqrt(0.5);
  const auto quats = at::tensor({1.0, 0.0, 0.0, 0.0, r, 0.0, r, 0.0}, at::kDouble).view({2, 4});
  const auto scales = at::full({2, 2}, 0.3, at::kDouble);  // ~6 px at 3 m
  const Tensor f = dama::render::antialiasing_factor(means, quats, scales, cam, 0.01);
  EXPECT_GT(f[0].item<double>(), 0.99);
  EXPECT_LT(f[1].item<double>(), 1e-6);
}

TEST(Antialiasing, GradientsMatchFiniteDifferences) {
  const Camera cam = test_camera(64);
  Batch b = random_batch(12, 0.003, 0.03);
  for (Tensor* t : {&b.means, &b.quats, &b.scales}) t->requires_grad_(true);
  const auto weights = at::rand({12}, at::kDouble);
  const auto loss = [&](const Batch& x) {
    return (dama::render::antialiasing_factor(x.means, x.quats, x.scales, cam, 0.01) * weights)
        .sum();
  };
  loss(b).backward();
  constexpr double h = 1e-6;
  for (Tensor* t : {&b.means, &b.quats, &b.scales}) {
    const Tensor analytic = t->grad().clone();
    at::NoGradGuard no_grad;
    auto flat = t->view(-1);
    for (int64_t k = 0; k < flat.numel(); ++k) {
      const double v = flat[k].item<double>();
      flat[k] = v + h;
      const double up = loss(b).item<double>();
      flat[k] = v - h;
      const double down = loss(b).item<double>();
      flat[k] = v;
      const double numeric = (up - down) / (2 * h);
      EXPECT_NEAR(analytic.view(-1)[k].item<double>(), numeric,
                  1e-5 * std::max(1.0, std::abs(numeric)))
          << "element " << k;
    }
  }
}

// The kernels scale each opacity by the factor themselves and differentiate it by hand: against
// the classic render of opacities scaled by antialiasing_factor() (libtorch ops, autograd).
TEST(Antialiasing, RasterizeScalesTheOpacitiesByTheFactor) {
  const Camera cam = test_camera(32);
  const Batch b = random_batch(30, 0.005, 0.08);
  const Splats s{b.means, b.quats, b.scales, at::full({30}, 0.8, at::kDouble),
                 at::rand({30, 3}, at::kDouble)};
  const Tensor cot_features = at::randn({32, 32, 3}, at::kDouble),
               cot_alpha = at::randn({32, 32, 1}, at::kDouble);
  auto leaves = [](const Splats& x) {
    return Splats{x.means.clone().requires_grad_(), x.quats.clone().requires_grad_(),
                  x.scales.clone().requires_grad_(), x.opacities.clone().requires_grad_(),
                  x.features.clone().requires_grad_()};
  };
  auto gradients = [&](const dama::render::RenderResult& r, const Splats& x) {
    return torch::autograd::grad({(r.features * cot_features).sum() + (r.alpha * cot_alpha).sum()},
                                 {x.means, x.quats, x.scales, x.opacities, x.features});
  };
  RasterSettings off;
  off.antialiased = false;
  for (const double var : {dama::render::kAntialiasVariance, 0.2}) {
    SCOPED_TRACE("variance " + std::to_string(var));
    RasterSettings on;
    on.antialiased = true;
    on.antialias_variance = var;
    const Splats fused = leaves(s), composed = leaves(s);
    Splats scaled = composed;
    scaled.opacities = composed.opacities *
                       dama::render::antialiasing_factor(composed.means, composed.quats,
                                                         composed.scales, cam, on.near_plane, var);
    const auto a = dama::render::rasterize(fused, cam, on);
    const auto c = dama::render::rasterize(scaled, cam, off);
    EXPECT_TRUE(at::allclose(a.features, c.features, 0, 1e-12));
    EXPECT_TRUE(at::allclose(a.alpha, c.alpha, 0, 1e-12));
    EXPECT_FALSE(at::allclose(a.alpha, dama::render::rasterize(s, cam, off).alpha, 0, 1e-3));
    const auto ga = gradients(a, fused), gc = gradients(c, composed);
    for (size_t i = 0; i < ga.size(); ++i) {
      EXPECT_GT(gc[i].abs().max().item<double>(), 0) << "input " << i;
      EXPECT_LE((ga[i] - gc[i]).abs().max().item<double>(), 1e-9 * gc[i].abs().max().item<double>())
          << "input " << i;
    }
  }
  RasterSettings bad;
  bad.antialias_variance = 0;
  EXPECT_THROW(dama::render::rasterize(s, cam, bad), dama::Error);
}

namespace {

// Half the excess width (px) of the α > 0.5 cover of a cylinder (radius 5 cm, axis y) tiled
// with round surfels tangent to it (σ 6 mm, spaced 2σ, opacity 0.999), seen side-on from 2.5 m
// at 256² (8.8 mm pixels), over its true projected width; mean over 8 sub-pixel camera shifts.
double cylinder_rim_overshoot(const RasterSettings& settings) {
  const double radius = 0.05, sigma = 0.006, spacing = 2 * sigma, distance = 2.5;
  const int around = static_cast<int>(2 * M_PI * radius / spacing), along = 30, res = 256;
  std::vector<double> means, frames;
  for (int i = 0; i < around; ++i) {
    const double t = 2 * M_PI * i / around, c = std::cos(t), s = std::sin(t);
    for (int j = 0; j < along; ++j) {
      means.insert(means.end(),
                   {radius * s, (j + 0.5 * (i % 2) - along / 2.0) * spacing, radius * c});
      frames.insert(frames.end(), {c, 0, s, 0, 1, 0, -s, 0, c});  // columns: u, v, normal
    }
  }
  const auto n = static_cast<std::int64_t>(means.size() / 3);
  const Splats splats{
      at::tensor(means, at::kDouble).view({n, 3}).to(at::kFloat),
      dama::geometry::matrix_to_quat(at::tensor(frames, at::kDouble).view({n, 3, 3}))
          .to(at::kFloat),
      at::full({n, 2}, sigma, at::kFloat), at::full({n}, 0.999, at::kFloat),
      at::ones({n, 1}, at::kFloat)};
  double covered = 0, fx = 0;
  constexpr int kShifts = 8;
  for (int k = 0; k < kShifts; ++k) {
    fx = dama::geometry::look_at({0, 0, distance}, {0, 0, 0}, {0, 1, 0}, 48.5, res, res).fx();
    const double dx = static_cast<double>(k) / kShifts * distance / fx;
    const Camera cam =
        dama::geometry::look_at({dx, 0, distance}, {dx, 0, 0}, {0, 1, 0}, 48.5, res, res);
    const auto alpha = dama::render::rasterize(splats, cam, settings).alpha;
    covered += (alpha.slice(0, res / 2 - 10, res / 2 + 10).squeeze(-1) > 0.5)
                   .sum(1)
                   .to(at::kDouble)
                   .mean()
                   .item<double>();
  }
  const double true_width =
      2 * radius / std::sqrt(1 - std::pow(radius / distance, 2)) * fx / distance;
  return (covered / kShifts - true_width) / 2;
}

}  // namespace

// The default variance keeps a shell of tangent surfels from rendering wider than its surface
// (scripts/rim_overshoot.py measures the same for more cases); the filter's own 1/8 does not.
TEST(Antialiasing, DefaultVarianceKeepsASurfelShellWithinItsSilhouette) {
  RasterSettings filter_variance;
  filter_variance.antialias_variance = 1.0 / 8;
  EXPECT_GT(cylinder_rim_overshoot(filter_variance), 0.05);
  const double overshoot = cylinder_rim_overshoot(RasterSettings{});
  EXPECT_LT(overshoot, 0.0);
  EXPECT_GT(overshoot, -0.3);
}

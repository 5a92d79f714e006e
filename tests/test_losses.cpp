// losses/: depth → points → normals, depth–normal consistency, L1, anisotropy, SSIM.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <functional>

#include "dama/core/error.h"
#include "dama/geometry/camera.h"
#include "dama/losses/anchored_losses.h"
#include "dama/losses/depth_normal.h"
#include "dama/losses/image_losses.h"
#include "dama/losses/regularisers.h"
#include "dama/render/rasterize.h"
#include "support/test_support.h"

using at::Tensor;
using dama::geometry::Camera;
using dama::geometry::Vec3;

namespace {

Camera tilted_camera(int width, int height) {
  Camera cam =
      dama::geometry::look_at({0.4, 1.3, 2.2}, {0.1, 0.9, 0}, {0, 1, 0}, 55.0, width, height);
  cam.K[2] += 3.25;  // off-centre principal point
  cam.K[5] -= 1.5;
  cam.K[1] = 0.7;  // a little skew
  return cam;
}

// Camera-space depth of the plane {x : n·(x − p0) = 0} along each pixel-centre ray, (H,W,1).
Tensor plane_depth(const Camera& cam, Vec3 p0, Vec3 n) {
  Tensor depth = at::zeros({cam.height, cam.width, 1}, at::kDouble);
  const Vec3 eye = cam.centre();
  for (int i = 0; i < cam.height; ++i) {
    for (int j = 0; j < cam.width; ++j) {
      const Vec3 far = cam.unproject(j + 0.5, i + 0.5, 1.0);  // point at z = 1 on the ray
      const Vec3 dir = far - eye;                             // z grows by 1 along dir
      const double s = dama::geometry::dot(n, p0 - eye) / dama::geometry::dot(n, dir);
      depth[i][j][0] = s;
    }
  }
  return depth;
}

// Central differences of f at x (float64), every element.
Tensor finite_differences(const std::function<double(const Tensor&)>& f, Tensor x,
                          double eps = 1e-6) {
  Tensor grad = at::zeros_like(x);
  Tensor flat = x.view({-1});
  Tensor g = grad.view({-1});
  for (int64_t i = 0; i < flat.numel(); ++i) {
    const double x0 = flat[i].item<double>();
    flat[i] = x0 + eps;
    const double fp = f(x);
    flat[i] = x0 - eps;
    const double fm = f(x);
    flat[i] = x0;
    g[i] = (fp - fm) / (2 * eps);
  }
  return grad;
}

Tensor autograd_gradient(const std::function<Tensor(const Tensor&)>& f, const Tensor& x) {
  const Tensor leaf = x.detach().clone().requires_grad_(true);
  return torch::autograd::grad({f(leaf)}, {leaf})[0];
}

void expect_gradient_matches_fd(const std::function<Tensor(const Tensor&)>& f, const Tensor& x,
                                double tol, const std::string& what) {
  const Tensor analytic = autograd_gradient(f, x);
  const Tensor fd = finite_differences(
      [&](const Tensor& v) {
        torch::NoGradGuard no_grad;
        return f(v).item<double>();
      },
      x.clone());
  EXPECT_GT(analytic.abs().max().item<double>(), 0) << what << ": no gradient";
  EXPECT_LE((analytic - fd).abs().max().item<double>(), tol * (1 + fd.abs().max().item<double>()))
      << what;
}

}  // namespace

TEST(DepthToPoints, MatchesCameraUnproject) {
  const Camera cam = tilted_camera(13, 9);
  const Tensor depth = 1 + at::rand({9, 13, 1}, at::kDouble);
  const Tensor pts = dama::losses::depth_to_points(depth, cam);
  const Tensor cpts = dama::losses::depth_to_camera_points(depth, cam);
  ASSERT_EQ(pts.sizes(), (at::IntArrayRef{9, 13, 3}));
  for (int i : {0, 4, 8}) {
    for (int j : {0, 6, 12}) {
      const double z = depth[i][j][0].item<double>();
      const Vec3 w = cam.unproject(j + 0.5, i + 0.5, z);
      EXPECT_NEAR(pts[i][j][0].item<double>(), w.x, 1e-12);
      EXPECT_NEAR(pts[i][j][1].item<double>(), w.y, 1e-12);
      EXPECT_NEAR(pts[i][j][2].item<double>(), w.z, 1e-12);
      const Vec3 c = cam.to_camera(w);
      EXPECT_NEAR(cpts[i][j][0].item<double>(), c.x, 1e-12);
      EXPECT_NEAR(cpts[i][j][2].item<double>(), z, 1e-12);
    }
  }
}

TEST(DepthToNormals, PlaneAtKnownOrientationGivesItsCameraFacingNormal) {
  const Camera cam = tilted_camera(24, 17);
  const Vec3 p0{0.1, 0.9, -0.3};
  for (Vec3 n : {Vec3{0, 0, 1}, Vec3{0.3, -0.2, 0.9}, Vec3{-0.5, 0.4, 0.6}}) {
    n = dama::geometry::normalized(n);
    // The camera-facing orientation: towards the camera centre.
    const Vec3 facing = dama::geometry::dot(n, cam.centre() - p0) > 0 ? n : -1.0 * n;
    const Tensor normals = dama::losses::depth_to_normals(plane_depth(cam, p0, n), cam);
    const Tensor inner = normals.slice(0, 1, 16).slice(1, 1, 23);
    const Tensor expected = at::tensor({facing.x, facing.y, facing.z}, at::kDouble).view({1, 1, 3});
    EXPECT_LE((inner - expected).abs().max().item<double>(), 1e-9);
    // The border is zero.
    EXPECT_EQ(normals[0].abs().max().item<double>(), 0.0);
    EXPECT_EQ(normals.select(1, 23).abs().max().item<double>(), 0.0);
  }
}

TEST(DepthToNormals, TinyImagesGiveZeros) {
  const Tensor n = dama::losses::points_to_normals(at::rand({2, 5, 3}));
  EXPECT_EQ(n.abs().max().item<float>(), 0.0f);
  EXPECT_DAMA_ERROR(dama::losses::points_to_normals(at::rand({4, 4, 2})), "points");
  EXPECT_DAMA_ERROR(dama::losses::depth_to_points(at::rand({3, 3, 1}), tilted_camera(4, 3)),
                    "depth");
}

TEST(DepthNormalLoss, VanishesForConsistentNormalsAndGrowsWithDisagreement) {
  const Camera cam = tilted_camera(20, 15);
  const Tensor depth = plane_depth(cam, {0, 0.9, -0.2}, dama::geometry::normalized({0.2, 0.1, 1}));
  const Tensor nd = dama::losses::depth_to_normals(depth, cam);
  Tensor interior = at::zeros({15, 20, 1}, at::kDouble);
  interior.slice(0, 1, 14).slice(1, 1, 19).fill_(1.0);
  EXPECT_NEAR(dama::losses::depth_normal_loss(nd, depth, cam, interior).item<double>(), 0.0, 1e-12);
  // Unweighted, the border pixels (N_depth = 0) count 1 each.
  const double border = 1.0 - 13.0 * 18.0 / (15.0 * 20.0);
  EXPECT_NEAR(dama::losses::depth_normal_loss(nd, depth, cam).item<double>(), border, 1e-12);
  EXPECT_NEAR(dama::losses::depth_normal_loss(-nd, depth, cam, interior).item<double>(),
              2.0 * 13 * 18 / (15.0 * 20), 1e-12);
}

TEST(DepthNormalLoss, GradientsMatchFiniteDifferences) {
  const Camera cam = tilted_camera(8, 7);
  const Tensor depth = 2 + 0.3 * at::rand({7, 8, 1}, at::kDouble);
  const Tensor normals = at::randn({7, 8, 3}, at::kDouble);
  expect_gradient_matches_fd(
      [&](const Tensor& d) { return dama::losses::depth_normal_loss(normals, d, cam); }, depth,
      1e-6, "depth");
  expect_gradient_matches_fd(
      [&](const Tensor& n) { return dama::losses::depth_normal_loss(n, depth, cam); }, normals,
      1e-6, "normals");
}

TEST(DepthNormalLoss, AgreesWithRasterizedSurfelNormals) {
  // One large opaque surfel filling the view: α = 0.99 everywhere inside, so N_rendered = 0.99 n
  // and the consistency term is 1 − 0.99 on interior pixels if both use the same conventions.
  // The surfel is tilted by ~2° so that its 3σ disc stays in front of the camera plane.
  const Camera cam = dama::geometry::look_at({0, 0, 2.0}, {0, 0, 0}, {0, 1, 0}, 40.0, 24, 20);
  dama::render::Splats s;
  s.means = at::zeros({1, 3});
  s.quats = at::tensor({1.0f, 0.015f, -0.012f, 0.3f}).view({1, 4});
  s.scales = at::tensor({10.0f, 10.0f}).view({1, 2});
  s.opacities = at::tensor({1.0f});
  s.features = at::ones({1, 1});
  const auto r = dama::render::rasterize(s, cam);
  const Tensor nd = dama::losses::depth_to_normals(r.depth, cam);
  const Tensor term = 1 - (r.normals * nd).sum(2);
  const Tensor inner = term.slice(0, 1, 19).slice(1, 1, 23);
  EXPECT_NEAR(inner.min().item<float>(), 0.01, 1e-3);
  EXPECT_NEAR(inner.max().item<float>(), 0.01, 1e-3);
}

TEST(L1Loss, IsTheMeanAbsoluteDifference) {
  const Tensor a = at::tensor({0.0, 1.0, 2.0, 3.0}, at::kDouble).view({1, 2, 2});
  const Tensor b = at::tensor({1.0, 1.0, 0.0, 3.5}, at::kDouble).view({1, 2, 2});
  EXPECT_NEAR(dama::losses::l1_loss(a, b).item<double>(), (1 + 0 + 2 + 0.5) / 4, 1e-15);
  const Tensor g =
      autograd_gradient([&](const Tensor& x) { return dama::losses::l1_loss(x, b); }, a);
  EXPECT_TRUE(at::allclose(g, at::tensor({-0.25, 0.0, 0.25, -0.25}, at::kDouble).view({1, 2, 2})));
  EXPECT_DAMA_ERROR(dama::losses::l1_loss(a, at::zeros({2, 2})), "l1_loss");
}

TEST(AnisotropyLoss, PenalisesRatiosAboveTheLimit) {
  const Tensor s = at::tensor({1.0, 1.0, 1.0, 6.0, 2.0, 0.5}, at::kDouble).view({3, 2});
  // Ratios 1, 6, 4 → penalties 0, 3, 1.
  EXPECT_NEAR(dama::losses::anisotropy_loss(s, 3.0).item<double>(), 4.0 / 3.0, 1e-12);
  EXPECT_NEAR(dama::losses::anisotropy_loss(s, 10.0).item<double>(), 0.0, 1e-12);
  EXPECT_EQ(dama::losses::anisotropy_loss(at::zeros({0, 2})).item<float>(), 0.0f);
  expect_gradient_matches_fd([](const Tensor& x) { return dama::losses::anisotropy_loss(x); }, s,
                             1e-6, "scales");
  const Tensor degenerate = at::tensor({0.0f, 1.0f}).view({1, 2});
  EXPECT_TRUE(std::isfinite(dama::losses::anisotropy_loss(degenerate).item<float>()));
  EXPECT_DAMA_ERROR(dama::losses::anisotropy_loss(at::zeros({3})), "scales");
}

TEST(ThinScaleLoss, TwoSidedPullsToTheThicknessTheCapOnlyFromAbove) {
  // Scales 1, 4 mm and 2, 8 mm against a 3 mm thickness: |s − t| = 2, 1, 1, 5; above it 0, 1, 0, 5.
  const Tensor log_scale =
      at::log(at::tensor({0.001, 0.004, 0.002, 0.008}, at::kDouble)).view({2, 2});
  EXPECT_NEAR(dama::losses::thin_scale(log_scale, 0.003).item<double>(), 0.00225, 1e-12);
  EXPECT_NEAR(dama::losses::thin_scale_cap(log_scale, 0.003).item<double>(), 0.0015, 1e-12);
  EXPECT_NEAR(dama::losses::thin_scale_cap(log_scale, 0.01).item<double>(), 0.0, 1e-15);
  const Tensor away =
      at::log(at::tensor({0.0011, 0.0042, 0.0019, 0.0083}, at::kDouble)).view({2, 2});
  for (auto f : {&dama::losses::thin_scale, &dama::losses::thin_scale_cap}) {
    expect_gradient_matches_fd([f](const Tensor& x) { return f(x, 0.003); }, away, 1e-6,
                               "log-scales");
  }
}

TEST(Ssim, IsOneForIdenticalImagesAndDropsWithNoise) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const Tensor img = at::rand({32, 40, 3}, gen, at::TensorOptions().dtype(at::kDouble));
  for (bool same : {true, false}) {
    dama::losses::SsimOptions o;
    o.same_padding = same;
    EXPECT_NEAR(dama::losses::ssim(img, img, o).item<double>(), 1.0, 1e-12);
    double previous = 1.0;
    for (double level : {0.02, 0.05, 0.1, 0.3}) {
      const Tensor noisy = img + level * at::randn(img.sizes(), gen, img.options());
      const double v = dama::losses::ssim(img, noisy, o).item<double>();
      EXPECT_LT(v, previous) << "noise " << level;
      previous = v;
      EXPECT_NEAR(v, dama::losses::ssim(noisy, img, o).item<double>(), 1e-12);  // symmetric
    }
    EXPECT_LT(previous, 0.8);
  }
  EXPECT_NEAR(dama::losses::ssim_loss(img, img).item<double>(), 0.0, 1e-12);
}

TEST(Ssim, ConstantImagesFollowTheClosedForm) {
  // Without structure, SSIM reduces to the luminance term (2ab + C1) / (a² + b² + C1).
  const double a = 0.3, b = 0.7, c1 = 1e-4;
  dama::losses::SsimOptions o;
  o.same_padding = false;
  const Tensor x = at::full({16, 16, 2}, a, at::kDouble), y = at::full({16, 16, 2}, b, at::kDouble);
  EXPECT_NEAR(dama::losses::ssim(x, y, o).item<double>(), (2 * a * b + c1) / (a * a + b * b + c1),
              1e-12);
  // Batched input gives the mean of the per-image values.
  const Tensor xb = at::stack({x, x}), yb = at::stack({y, x});
  EXPECT_NEAR(dama::losses::ssim(xb, yb, o).item<double>(),
              0.5 * ((2 * a * b + c1) / (a * a + b * b + c1) + 1.0), 1e-12);
  EXPECT_DAMA_ERROR(dama::losses::ssim(at::zeros({8, 8, 1}), at::zeros({8, 8, 1}), o), "ssim");
}

TEST(Ssim, GradientsMatchFiniteDifferences) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const Tensor a = at::rand({9, 8, 2}, gen, at::TensorOptions().dtype(at::kDouble));
  const Tensor b = at::rand({9, 8, 2}, gen, at::TensorOptions().dtype(at::kDouble));
  dama::losses::SsimOptions o;
  o.window = 5;
  expect_gradient_matches_fd([&](const Tensor& x) { return dama::losses::ssim_loss(x, b, o); }, a,
                             1e-6, "ssim");
}

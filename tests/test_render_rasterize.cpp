// render::rasterize against the dense reference (forward and VJPs), against float64 finite
// differences, on degenerate input, and for determinism across thread counts.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <functional>
#include <vector>

#include "dama/core/error.h"
#include "dama/core/rng.h"
#include "dama/geometry/camera.h"
#include "dama/render/cpu/raster_cpu.h"
#include "dama/render/rasterize.h"
#include "dama/render/reference.h"
#include "support/test_support.h"

using at::Tensor;
using dama::geometry::Camera;
using dama::geometry::Vec3;
using dama::render::RasterSettings;
using dama::render::RenderResult;
using dama::render::Splats;

namespace {

// Camera looking at the origin from ~3 m, off-centre principal point, optional skew.
Camera test_camera(int width, int height, double skew = 0.0) {
  Camera cam = dama::geometry::look_at({0.3, -0.2, 3.0}, {0, 0, 0}, {0, 1, 0}, 50.0, width, height);
  cam.K[2] += 0.13 * width;
  cam.K[5] -= 0.07 * height;
  cam.K[1] = skew;
  return cam;
}

// Unit quaternion (w,x,y,z) of the rotation with columns a, b, c.
std::array<double, 4> quat_from_axes(Vec3 a, Vec3 b, Vec3 c) {
  const double m00 = a.x, m10 = a.y, m20 = a.z, m01 = b.x, m11 = b.y, m21 = b.z, m02 = c.x,
               m12 = c.y, m22 = c.z;
  const double tr = m00 + m11 + m22;
  double w, x, y, z;
  if (tr > 0) {
    const double s = 2 * std::sqrt(1 + tr);
    w = s / 4, x = (m21 - m12) / s, y = (m02 - m20) / s, z = (m10 - m01) / s;
  } else if (m00 > m11 && m00 > m22) {
    const double s = 2 * std::sqrt(1 + m00 - m11 - m22);
    w = (m21 - m12) / s, x = s / 4, y = (m01 + m10) / s, z = (m02 + m20) / s;
  } else if (m11 > m22) {
    const double s = 2 * std::sqrt(1 + m11 - m00 - m22);
    w = (m02 - m20) / s, x = (m01 + m10) / s, y = s / 4, z = (m12 + m21) / s;
  } else {
    const double s = 2 * std::sqrt(1 + m22 - m00 - m11);
    w = (m10 - m01) / s, x = (m02 + m20) / s, y = (m12 + m21) / s, z = s / 4;
  }
  return {w, x, y, z};
}

Vec3 random_unit(dama::Rng& rng) {
  return dama::geometry::normalized({rng.normal(), rng.normal(), rng.normal()});
}

struct SceneSpec {
  int count = 300;
  int channels = 3;
  double opacity_lo = 0.05, opacity_hi = 0.95;
  double scale_lo = 0.01, scale_hi = 0.2;
  double extent = 1.8;        // half width of the box the centres are drawn from
  double edge_on = 0.05;      // share of splats almost edge-on to the camera
  double behind = 0.05;       // share behind the camera
  double near_camera = 0.02;  // share close to the camera (some cross its plane: culled)
  uint64_t seed = 1;
};

Splats random_splats(const SceneSpec& spec, const Camera& cam, at::ScalarType dtype = at::kFloat) {
  dama::Rng rng(spec.seed);
  const int n = spec.count;
  std::vector<double> means, quats, scales, opacities, features;
  const Vec3 eye = cam.centre();
  for (int i = 0; i < n; ++i) {
    Vec3 p{rng.uniform(-spec.extent, spec.extent), rng.uniform(-spec.extent, spec.extent) * 0.8,
           rng.uniform(-1, 1)};
    const double kind = rng.uniform();
    if (kind < spec.behind) {
      p = eye + rng.uniform(0.2, 1.5) * dama::geometry::normalized(eye) +
          Vec3{rng.normal(0, 0.5), rng.normal(0, 0.5), 0};
    } else if (kind < spec.behind + spec.near_camera) {
      p = eye - rng.uniform(0.05, 0.6) * dama::geometry::normalized(eye) +
          Vec3{rng.normal(0, 0.05), rng.normal(0, 0.05), 0};
    }
    std::array<double, 4> q;
    if (rng.uniform() < spec.edge_on) {
      // Normal almost perpendicular to the viewing ray (tilted by ~1e-3 rad to keep its facing sign
      // well defined).
      const Vec3 ray = dama::geometry::normalized(p - eye);
      Vec3 nrm = dama::geometry::normalized(dama::geometry::cross(ray, random_unit(rng)));
      nrm = dama::geometry::normalized(nrm + (rng.uniform() < 0.5 ? 1e-3 : -1e-3) * ray);
      const Vec3 tu = dama::geometry::normalized(dama::geometry::cross(nrm, random_unit(rng)));
      q = quat_from_axes(tu, dama::geometry::cross(nrm, tu), nrm);
      const double s = rng.uniform(0.5, 2.0);
      for (double& v : q) v *= s;
    } else {
      q = {rng.normal(), rng.normal(), rng.normal(), rng.normal()};
    }
    means.insert(means.end(), {p.x, p.y, p.z});
    quats.insert(quats.end(), q.begin(), q.end());
    for (int k = 0; k < 2; ++k) {
      scales.push_back(std::exp(rng.uniform(std::log(spec.scale_lo), std::log(spec.scale_hi))));
    }
    opacities.push_back(rng.uniform(spec.opacity_lo, spec.opacity_hi));
    for (int c = 0; c < spec.channels; ++c) features.push_back(rng.uniform());
  }
  auto make = [&](const std::vector<double>& v, std::vector<int64_t> shape) {
    return at::tensor(v, at::kDouble).view(shape).to(dtype);
  };
  Splats s;
  s.means = make(means, {n, 3});
  s.quats = make(quats, {n, 4});
  s.scales = make(scales, {n, 2});
  s.opacities = make(opacities, {n});
  s.features = make(features, {n, spec.channels});
  return s;
}

Splats converted(const Splats& s, at::ScalarType dtype, bool requires_grad = false) {
  auto c = [&](const Tensor& t) {
    return t.to(dtype).detach().clone().requires_grad_(requires_grad);
  };
  return {c(s.means), c(s.quats), c(s.scales), c(s.opacities), c(s.features)};
}

std::vector<Tensor> inputs_of(const Splats& s) {
  return {s.means, s.quats, s.scales, s.opacities, s.features};
}

const char* kInputNames[] = {"means", "quats", "scales", "opacities", "features"};

double max_abs_diff(const Tensor& a, const Tensor& b) {
  if (a.numel() == 0) return 0.0;
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

double relative_error(const Tensor& a, const Tensor& b) {
  const double denom = b.to(at::kDouble).norm().item<double>();
  const double num = (a.to(at::kDouble) - b.to(at::kDouble)).norm().item<double>();
  return num / std::max(denom, 1e-12);
}

bool all_finite(const Tensor& t) {
  return !t.defined() || at::isfinite(t).all().item<bool>();
}

struct Cotangents {
  Tensor features, alpha, depth, normals;
};

Cotangents random_cotangents(const Camera& cam, int64_t channels, uint64_t seed) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  auto r = [&](std::vector<int64_t> shape) {
    return at::randn(shape, gen, at::TensorOptions().dtype(at::kDouble));
  };
  return {r({cam.height, cam.width, channels}), r({cam.height, cam.width, 1}),
          r({cam.height, cam.width, 1}), r({cam.height, cam.width, 3})};
}

Tensor weighted_sum(const RenderResult& r, const Cotangents& g) {
  const auto dt = r.features.scalar_type();
  return (r.features * g.features.to(dt)).sum() + (r.alpha * g.alpha.to(dt)).sum() +
         (r.depth * g.depth.to(dt)).sum() + (r.normals * g.normals.to(dt)).sum();
}

std::vector<Tensor> vjp(const RenderResult& r, const Splats& s, const Cotangents& g) {
  const Tensor loss = weighted_sum(r, g);
  return torch::autograd::grad({loss}, inputs_of(s), {}, false, false, true);
}

void expect_forward_close(const RenderResult& a, const RenderResult& b, double tol,
                          const std::string& what) {
  EXPECT_LE(max_abs_diff(a.features, b.features), tol) << what << ": features";
  EXPECT_LE(max_abs_diff(a.alpha, b.alpha), tol) << what << ": alpha";
  EXPECT_LE(max_abs_diff(a.depth * a.alpha, b.depth * b.alpha), tol) << what << ": depth · alpha";
  EXPECT_LE(max_abs_diff(a.normals, b.normals), tol) << what << ": normals";
  EXPECT_LE(max_abs_diff(a.median_depth, b.median_depth), 10 * tol) << what << ": median depth";
  // Expected depth itself where the pixel is not nearly empty (elsewhere D/A amplifies rounding).
  const Tensor solid = (b.alpha > 0.05).to(at::kDouble);
  EXPECT_LE(max_abs_diff(a.depth * solid, b.depth * solid), 10 * tol) << what << ": depth";
}

RasterSettings settings_with_background(int64_t channels, at::ScalarType dtype) {
  RasterSettings st;
  st.background = at::linspace(0.1, 0.9, channels, at::TensorOptions().dtype(dtype));
  return st;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Forward

struct ForwardCase {
  int count, width, height;
  uint64_t seed;
};

class ForwardVsReference : public ::testing::TestWithParam<ForwardCase> {};

TEST_P(ForwardVsReference, Float32KernelMatchesFloat64Reference) {
  const ForwardCase fc = GetParam();
  const Camera cam = test_camera(fc.width, fc.height);
  SceneSpec spec;
  spec.count = fc.count;
  spec.seed = fc.seed;
  const Splats s = random_splats(spec, cam);
  const RasterSettings st = settings_with_background(3, at::kFloat);
  torch::NoGradGuard no_grad;
  const RenderResult kernel = dama::render::rasterize(s, cam, st);
  const RenderResult ref = dama::render::reference_rasterize(
      converted(s, at::kDouble), cam, settings_with_background(3, at::kDouble));
  // The scene must exercise what it claims to: covered and thinly covered pixels.
  EXPECT_GT((ref.alpha > 0.5).sum().item<int64_t>(), 0);
  EXPECT_GT((ref.alpha < 0.3).sum().item<int64_t>(), 0);
  expect_forward_close(kernel, ref, 1e-4, "float32");
}

INSTANTIATE_TEST_SUITE_P(Scenes, ForwardVsReference,
                         ::testing::Values(ForwardCase{200, 64, 64, 11},
                                           ForwardCase{1000, 96, 64, 12},
                                           ForwardCase{2000, 128, 96, 13},
                                           ForwardCase{500, 64, 88, 14}),
                         [](const ::testing::TestParamInfo<ForwardCase>& info) {
                           const ForwardCase& c = info.param;
                           return "n" + std::to_string(c.count) + "_" + std::to_string(c.width) +
                                  "x" + std::to_string(c.height);
                         });

TEST(Rasterize, OpaqueLayersMatchReferenceInBothPrecisions) {
  // o ≥ 0.99 clamps α at 0.99, so two clamped layers reach T = 1e-4 exactly: the early stop is then
  // decided by the last bit (float32 stops, float64 blends once more). float64 kernel and
  // reference agree everywhere; float32 is compared where the pixel is not saturated.
  const Camera cam = test_camera(64, 48);
  SceneSpec spec;
  spec.count = 400;
  spec.opacity_lo = 0.99;
  spec.opacity_hi = 0.999;
  spec.scale_lo = 0.05;
  spec.seed = 21;
  const Splats s = random_splats(spec, cam, at::kDouble);
  torch::NoGradGuard no_grad;
  const RenderResult k64 = dama::render::rasterize(s, cam);
  const RenderResult r64 = dama::render::reference_rasterize(s, cam);
  expect_forward_close(k64, r64, 1e-9, "float64");
  EXPECT_GT((r64.alpha > 0.999).sum().item<int64_t>(), 0);  // saturated pixels exist
  RenderResult k32 = dama::render::rasterize(converted(s, at::kFloat), cam);
  RenderResult r = r64;
  const Tensor keep = ((r64.alpha < 0.9998) & (k32.alpha < 0.9998)).to(at::kDouble);
  EXPECT_GT(keep.sum().item<double>(), 0.5 * keep.numel());
  for (RenderResult* x : {&k32, &r}) {
    x->features = x->features * keep;
    x->alpha = x->alpha * keep;
    x->depth = x->depth * keep;
    x->median_depth = x->median_depth * keep;
    x->normals = x->normals * keep;
  }
  expect_forward_close(k32, r, 1e-4, "float32");
}

TEST(Rasterize, SkewedIntrinsicsMatchReference) {
  const Camera cam = test_camera(64, 48, /*skew=*/3.5);
  SceneSpec spec;
  spec.count = 400;
  spec.seed = 5;
  const Splats s = random_splats(spec, cam, at::kDouble);
  torch::NoGradGuard no_grad;
  expect_forward_close(dama::render::rasterize(s, cam), dama::render::reference_rasterize(s, cam),
                       1e-9, "float64");
}

TEST(Rasterize, TileSizeDoesNotChangeTheImage) {
  const Camera cam = test_camera(70, 45);
  SceneSpec spec;
  spec.count = 500;
  const Splats s = random_splats(spec, cam);
  torch::NoGradGuard no_grad;
  const RenderResult a = dama::render::rasterize(s, cam);
  for (int ts : {1, 5, 8, 32, 64}) {
    RasterSettings st;
    st.tile_size = ts;
    const RenderResult b = dama::render::rasterize(s, cam, st);
    EXPECT_TRUE(at::equal(a.features, b.features)) << "tile size " << ts;
    EXPECT_TRUE(at::equal(a.depth, b.depth)) << "tile size " << ts;
    EXPECT_TRUE(at::equal(a.normals, b.normals)) << "tile size " << ts;
  }
}

TEST(Rasterize, FrontoParallelSplatGivesItsDepthAndCameraFacingNormal) {
  // Camera at the origin looking down +z (world = camera frame).
  Camera cam = dama::geometry::look_at({0, 0, 0}, {0, 0, 1}, {0, -1, 0}, 60.0, 33, 33);
  for (double flip : {1.0, -1.0}) {
    Splats s;
    // Rotation by π about x flips the splat normal from +z to −z; both must render facing −z.
    s.means = at::tensor({0.0, 0.0, 2.0}).view({1, 3});
    s.quats = flip > 0 ? at::tensor({1.0, 0.0, 0.0, 0.0}).view({1, 4})
                       : at::tensor({0.0, 1.0, 0.0, 0.0}).view({1, 4});
    s.scales = at::tensor({1.0, 1.0}).view({1, 2});
    s.opacities = at::tensor({0.5});
    s.features = at::tensor({0.25, 0.5}).view({1, 2});
    RasterSettings classic;  // o itself at the centre, not o scaled by the anti-aliasing factor
    classic.antialiased = false;
    const RenderResult r = dama::render::rasterize(s, cam, classic);
    const auto centre = [&](const Tensor& t) { return t[16][16]; };
    EXPECT_NEAR(centre(r.alpha).item<double>(), 0.5, 1e-6);
    EXPECT_NEAR(centre(r.depth).item<double>(), 2.0, 1e-5);
    EXPECT_NEAR(centre(r.median_depth).item<double>(), 2.0, 1e-5);
    EXPECT_NEAR(centre(r.features)[1].item<double>(), 0.25, 1e-6);
    EXPECT_NEAR(centre(r.normals)[2].item<double>(), -0.5, 1e-6);
    EXPECT_NEAR(centre(r.normals)[0].item<double>(), 0.0, 1e-6);
  }
}

// ---------------------------------------------------------------------------------------------
// Backward

struct VjpCase {
  int count, width, height, channels;
  uint64_t seed;
  double opacity_hi;
};

class VjpVsReference : public ::testing::TestWithParam<VjpCase> {};

TEST_P(VjpVsReference, EveryInputMatchesAutogradOfTheReference) {
  const VjpCase vc = GetParam();
  const Camera cam = test_camera(vc.width, vc.height);
  SceneSpec spec;
  spec.count = vc.count;
  spec.channels = vc.channels;
  spec.seed = vc.seed;
  spec.opacity_hi = vc.opacity_hi;
  const Splats base = random_splats(spec, cam, at::kDouble);
  const Cotangents g = random_cotangents(cam, vc.channels, vc.seed + 100);

  const Splats s64 = converted(base, at::kDouble, true);
  const std::vector<Tensor> ref =
      vjp(dama::render::reference_rasterize(s64, cam,
                                            settings_with_background(vc.channels, at::kDouble)),
          s64, g);
  const Splats k64 = converted(base, at::kDouble, true);
  const std::vector<Tensor> ker64 =
      vjp(dama::render::rasterize(k64, cam, settings_with_background(vc.channels, at::kDouble)),
          k64, g);
  const Splats k32 = converted(base, at::kFloat, true);
  const std::vector<Tensor> ker32 = vjp(
      dama::render::rasterize(k32, cam, settings_with_background(vc.channels, at::kFloat)), k32, g);
  for (size_t i = 0; i < ref.size(); ++i) {
    ASSERT_GT(ref[i].norm().item<double>(), 0) << kInputNames[i];
    EXPECT_LE(relative_error(ker64[i], ref[i]), 1e-9) << "float64 " << kInputNames[i];
    EXPECT_LE(relative_error(ker32[i], ref[i]), 1e-3) << "float32 " << kInputNames[i];
    EXPECT_TRUE(all_finite(ker32[i])) << kInputNames[i];
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, VjpVsReference,
                         ::testing::Values(VjpCase{220, 64, 48, 3, 31, 0.95},
                                           VjpCase{250, 48, 64, 1, 32, 0.95},
                                           VjpCase{200, 40, 40, 7, 33, 0.999},
                                           VjpCase{200, 56, 40, 8, 34, 0.95}),
                         [](const ::testing::TestParamInfo<VjpCase>& info) {
                           const VjpCase& c = info.param;
                           return "n" + std::to_string(c.count) + "_" + std::to_string(c.width) +
                                  "x" + std::to_string(c.height) + "_C" +
                                  std::to_string(c.channels) +
                                  (c.opacity_hi > 0.99 ? "_opaque" : "");
                         });

// Central differences of the float64 kernel for every input element of a tiny scene.
TEST(Rasterize, Float64GradientsMatchFiniteDifferences) {
  Camera cam = dama::geometry::look_at({0.1, 0.05, 3.0}, {0, 0, 0}, {0, 1, 0}, 50.0, 24, 18);
  cam.K[2] += 1.7;
  Splats s;
  // Five overlapping splats: two large tilted ones, one small enough for the low-pass filter to
  // win, one with o = 0.998, and a large opaque one behind them whose core is clamped at α = 0.99.
  s.means = at::tensor({0.1, 0.05, 0.0, -0.15, 0.0, 0.3, 0.05, -0.1, 0.2, -0.05, 0.1, -0.25, 0.05,
                        0.1, -0.6},
                       at::kDouble)
                .view({5, 3});
  s.quats = at::tensor({0.9, 0.3,  -0.2, 0.1, 0.7, -0.1, 0.6, 0.2, 1.1,  0.05,
                        0.1, -0.3, 0.8,  0.4, 0.3, 0.3,  1.0, 0.2, -0.1, 0.05},
                       at::kDouble)
                .view({5, 4});
  s.scales =
      at::tensor({0.35, 0.2, 0.25, 0.4, 0.03, 0.05, 0.3, 0.25, 0.9, 0.7}, at::kDouble).view({5, 2});
  s.opacities = at::tensor({0.6, 0.45, 0.8, 0.998, 1.0}, at::kDouble);
  s.features =
      at::tensor({0.9, 0.1, 0.3, 0.2, 0.8, 0.5, 0.4, 0.6, 0.9, 0.7, 0.7, 0.2, 0.3, 0.3, 0.6},
                 at::kDouble)
          .view({5, 3});
  const RasterSettings st = settings_with_background(3, at::kDouble);
  const Cotangents g = random_cotangents(cam, 3, 77);

  const Splats leaf = converted(s, at::kDouble, true);
  const std::vector<Tensor> analytic = vjp(dama::render::rasterize(leaf, cam, st), leaf, g);
  const auto loss = [&](const Splats& x) {
    torch::NoGradGuard no_grad;
    return weighted_sum(dama::render::rasterize(x, cam, st), g).item<double>();
  };
  const double eps = 1e-6;
  std::vector<Tensor> inputs = inputs_of(s);
  for (size_t i = 0; i < inputs.size(); ++i) {
    Tensor flat = inputs[i].view({-1});
    const Tensor a = analytic[i].reshape({-1});
    double worst = 0;
    for (int64_t j = 0; j < flat.numel(); ++j) {
      const double x0 = flat[j].item<double>();
      flat[j] = x0 + eps;
      const double lp = loss(s);
      flat[j] = x0 - eps;
      const double lm = loss(s);
      flat[j] = x0;
      const double fd = (lp - lm) / (2 * eps);
      const double an = a[j].item<double>();
      worst = std::max(worst, std::abs(fd - an) / (1e-3 + std::abs(an)));
    }
    EXPECT_LE(worst, 1e-5) << kInputNames[i];
    EXPECT_GT(a.abs().max().item<double>(), 1e-3) << kInputNames[i] << " has no gradient at all";
  }
}

TEST(Rasterize, BackgroundAndChannelCountsMatchReference) {
  for (int channels : {1, 3, 7, 8}) {
    const Camera cam = test_camera(40, 30);
    SceneSpec spec;
    spec.count = 120;
    spec.channels = channels;
    spec.seed = 40 + channels;
    const Splats base = random_splats(spec, cam, at::kDouble);
    RasterSettings st = settings_with_background(channels, at::kDouble);
    st.background.requires_grad_(true);
    const Cotangents g = random_cotangents(cam, channels, 9);
    const Splats k = converted(base, at::kDouble, true);
    const RenderResult rk = dama::render::rasterize(k, cam, st);
    auto inputs = inputs_of(k);
    inputs.push_back(st.background);
    const auto gk = torch::autograd::grad({weighted_sum(rk, g)}, inputs);
    const Splats r = converted(base, at::kDouble, true);
    const RenderResult rr = dama::render::reference_rasterize(r, cam, st);
    auto rinputs = inputs_of(r);
    rinputs.push_back(st.background);
    const auto gr = torch::autograd::grad({weighted_sum(rr, g)}, rinputs);
    expect_forward_close(rk, rr, 1e-9, "C = " + std::to_string(channels));
    ASSERT_EQ(rk.features.size(2), channels);
    for (size_t i = 0; i < gk.size(); ++i) {
      EXPECT_LE(relative_error(gk[i], gr[i]), 1e-9) << "C = " << channels << " input " << i;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Edge cases

TEST(Rasterize, ZeroSplatsGiveTheBackground) {
  const Camera cam = test_camera(17, 9);
  Splats s;
  s.means = at::zeros({0, 3}).requires_grad_(true);
  s.quats = at::zeros({0, 4}).requires_grad_(true);
  s.scales = at::zeros({0, 2}).requires_grad_(true);
  s.opacities = at::zeros({0}).requires_grad_(true);
  s.features = at::zeros({0, 3}).requires_grad_(true);
  const RasterSettings st = settings_with_background(3, at::kFloat);
  const RenderResult r = dama::render::rasterize(s, cam, st);
  EXPECT_TRUE(at::allclose(r.features, st.background.view({1, 1, 3}).expand({9, 17, 3})));
  EXPECT_EQ(r.alpha.abs().max().item<float>(), 0.0f);
  EXPECT_EQ(r.depth.abs().max().item<float>(), 0.0f);
  EXPECT_EQ(r.normals.abs().max().item<float>(), 0.0f);
  const auto grads = vjp(r, s, random_cotangents(cam, 3, 1));
  EXPECT_EQ(grads[0].size(0), 0);
  const RenderResult ref = dama::render::reference_rasterize(s, cam, st);
  expect_forward_close(r, ref, 0, "empty");
}

TEST(Rasterize, OneByOneImageMatchesReference) {
  Camera cam = dama::geometry::look_at({0, 0, 3}, {0, 0, 0}, {0, 1, 0}, 30.0, 1, 1);
  SceneSpec spec;
  spec.count = 60;
  spec.extent = 0.3;
  spec.scale_lo = 0.1;
  spec.scale_hi = 0.5;
  const Splats base = random_splats(spec, cam, at::kDouble);
  const Cotangents g = random_cotangents(cam, 3, 4);
  const Splats k = converted(base, at::kDouble, true);
  const Splats r = converted(base, at::kDouble, true);
  const RenderResult rk = dama::render::rasterize(k, cam);
  const RenderResult rr = dama::render::reference_rasterize(r, cam);
  EXPECT_GT(rr.alpha.item<double>(), 0.1);
  expect_forward_close(rk, rr, 1e-9, "1x1");
  const auto gk = vjp(rk, k, g), gr = vjp(rr, r, g);
  for (size_t i = 0; i < gk.size(); ++i) EXPECT_LE(relative_error(gk[i], gr[i]), 1e-9);
}

TEST(Rasterize, DegenerateSplatsStayFinite) {
  const Camera cam = test_camera(48, 40);
  const Vec3 eye = cam.centre();
  const Vec3 fwd = dama::geometry::normalized(Vec3{0, 0, 0} - eye);
  // Exactly edge-on: the splat plane contains the camera centre.
  const Vec3 side = dama::geometry::normalized(dama::geometry::cross(fwd, {0, 1, 0}));
  const auto edge_q = quat_from_axes(fwd, dama::geometry::cross(side, fwd), side);
  const Vec3 near_p = eye + 0.01 * fwd;  // centre exactly at the near plane (0.01)
  std::vector<double> means = {0,   0,   0,    0.2, 0.1,      0,        -0.2,     0,
                               0.1, 0,   0,    0,   near_p.x, near_p.y, near_p.z, 0.1,
                               0.1, 0.1, 0.05, 0,   0,        eye.x,    eye.y,    eye.z + 0.5};
  std::vector<double> quats = {
      1, 0, 0, 0, 1,   0,   0,   0,   0, 0, 0, 0, edge_q[0], edge_q[1], edge_q[2], edge_q[3],
      1, 0, 0, 0, 0.3, 0.1, 0.2, 0.9, 1, 0, 0, 0, 1,         0,         0,         0};
  std::vector<double> scales = {0,   0,   0.1, 0,   0.1,   0.1,   0.2, 0.2,
                                0.5, 0.5, 1e6, 1e6, 1e-12, 1e-12, 0.3, 0.3};
  std::vector<double> opac = {0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 1.0, 0.9};
  Splats base;
  base.means = at::tensor(means, at::kDouble).view({8, 3});
  base.quats = at::tensor(quats, at::kDouble).view({8, 4});
  base.scales = at::tensor(scales, at::kDouble).view({8, 2});
  base.opacities = at::tensor(opac, at::kDouble);
  base.features = at::rand({8, 3}, at::kDouble);
  for (const bool antialiased : {false, true}) {
    RasterSettings st;
    st.antialiased = antialiased;
    for (auto dtype : {at::kFloat, at::kDouble}) {
      SCOPED_TRACE(std::string(dtype == at::kFloat ? "float32" : "float64") +
                   (antialiased ? ", anti-aliased" : ", classic"));
      const Splats s = converted(base, dtype, true);
      const RenderResult r = dama::render::rasterize(s, cam, st);
      for (const Tensor& t : {r.features, r.alpha, r.depth, r.median_depth, r.normals}) {
        EXPECT_TRUE(all_finite(t));
      }
      const auto grads = vjp(r, s, random_cotangents(cam, 3, 2));
      for (size_t i = 0; i < grads.size(); ++i) EXPECT_TRUE(all_finite(grads[i])) << kInputNames[i];
      const Splats sr = converted(base, dtype, true);
      const RenderResult rr = dama::render::reference_rasterize(sr, cam, st);
      // Anti-aliased, zero factors can cull every splat: then nothing depends on the inputs.
      if (!rr.alpha.requires_grad()) continue;
      const auto rgrads = vjp(rr, sr, random_cotangents(cam, 3, 2));
      for (size_t i = 0; i < rgrads.size(); ++i)
        EXPECT_TRUE(all_finite(rgrads[i])) << kInputNames[i];
    }
  }
}

TEST(Rasterize, IsBitIdenticalForAnyThreadCountAndRun) {
  const Camera cam = test_camera(128, 96);
  SceneSpec spec;
  spec.count = 1500;
  spec.seed = 99;
  const Splats base = random_splats(spec, cam);
  const Cotangents g = random_cotangents(cam, 3, 5);
  const int saved_threads = at::get_num_threads();
  auto run = [&](int threads) {
    at::set_num_threads(threads);
    const Splats s = converted(base, at::kFloat, true);
    const RenderResult r = dama::render::rasterize(s, cam, settings_with_background(3, at::kFloat));
    std::vector<Tensor> out = vjp(r, s, g);
    out.insert(out.end(), {r.features, r.alpha, r.depth, r.median_depth, r.normals});
    return out;
  };
  const auto one = run(1);
  const auto two = run(2);
  const auto again = run(2);
  const auto four = run(4);
  at::set_num_threads(saved_threads);
  for (size_t i = 0; i < one.size(); ++i) {
    EXPECT_TRUE(at::equal(one[i], two[i])) << "output " << i << ": 1 vs 2 threads";
    EXPECT_TRUE(at::equal(two[i], again[i])) << "output " << i << ": run to run";
    EXPECT_TRUE(at::equal(one[i], four[i])) << "output " << i << ": 1 vs 4 threads";
  }
}

TEST(Rasterize, IsBitIdenticalForEveryPackWidth) {
  // SSE2 (4 float lanes) and AVX2 (8 lanes, where the CPU has it) run the same lane code.
  const Camera cam = test_camera(77, 53);
  SceneSpec spec;
  spec.count = 800;
  spec.seed = 17;
  const Splats base = random_splats(spec, cam);
  const Cotangents g = random_cotangents(cam, 3, 6);
  auto run = [&](int bytes) {
    dama::render::cpu::set_max_pack_bytes(bytes);
    const Splats s = converted(base, at::kFloat, true);
    const RenderResult r = dama::render::rasterize(s, cam);
    std::vector<Tensor> out = vjp(r, s, g);
    out.insert(out.end(), {r.features, r.alpha, r.depth, r.median_depth, r.normals});
    return out;
  };
  const auto wide = run(32);
  const int used = dama::render::cpu::pack_bytes();
  const auto narrow = run(16);
  EXPECT_EQ(dama::render::cpu::pack_bytes(), 16);
  dama::render::cpu::set_max_pack_bytes(32);
  if (used == 16) GTEST_SKIP() << "this CPU has no AVX2: only one pack width to run";
  for (size_t i = 0; i < wide.size(); ++i) {
    EXPECT_TRUE(at::equal(wide[i], narrow[i])) << "output " << i;
  }
}

TEST(Rasterize, BadInputNamesTheField) {
  const Camera cam = test_camera(8, 8);
  SceneSpec spec;
  spec.count = 4;
  const Splats good = random_splats(spec, cam);
  Splats s = good;
  s.means = at::zeros({4, 2});
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.means");
  s = good;
  s.quats = at::zeros({4, 4}, at::kDouble);
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.quats");
  s = good;
  s.scales = at::zeros({3, 2});
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.scales");
  s = good;
  s.opacities = at::zeros({4, 2});
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.opacities");
  s = good;
  s.features = at::zeros({4, 0});
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.features");
  RasterSettings st;
  st.background = at::zeros({4});
  EXPECT_DAMA_ERROR(dama::render::rasterize(good, cam, st), "settings.background");
  st = RasterSettings{};
  st.tile_size = 0;
  EXPECT_DAMA_ERROR(dama::render::rasterize(good, cam, st), "settings.tile_size");
  Camera bad = cam;
  bad.name = "cam7";
  bad.K[0] = -1;
  EXPECT_DAMA_ERROR(dama::render::rasterize(good, bad), "cam7");
  s = good;
  s.means = at::zeros({4, 3}, at::TensorOptions().device(at::kMeta));
  EXPECT_DAMA_ERROR(dama::render::rasterize(s, cam), "splats.means");  // no kernels there
}

// Runs where this build has the CUDA kernels and libtorch sees a CUDA device (a CUDA libtorch on a
// GPU machine: scripts/device_check.sh); skipped elsewhere.
TEST(Rasterize, DevicesAreSelectedByNameAndAnUnusableOneIsRefusedWithItsReason) {
  using dama::render::select_device;
  EXPECT_EQ(select_device("cpu"), at::Device(at::kCPU));
  const bool cuda = dama::render::cuda_kernels_built() && torch::cuda::is_available();
  EXPECT_EQ(select_device("auto"), cuda ? at::Device(at::kCUDA, 0) : at::Device(at::kCPU));
  EXPECT_DAMA_ERROR(select_device("gpu"), "--device: 'gpu' is not a device: cpu, cuda, cuda:N");
  EXPECT_DAMA_ERROR(select_device("cuda:x", "device"), "device: 'cuda:x' is not a device");
  EXPECT_DAMA_ERROR(select_device("cuda:"), "is not a device");
  EXPECT_DAMA_ERROR(select_device("CPU"), "is not a device");
  EXPECT_DAMA_ERROR(select_device("cuda:99999"), "is not a device");
  const std::string lacking = !dama::render::cuda_kernels_built() ? "this build has no CUDA kernels"
                              : !torch::cuda::is_available()      ? "libtorch sees no CUDA device"
                                                                  : "";
  if (lacking.empty()) {
    EXPECT_EQ(select_device("cuda"), at::Device(at::kCUDA, 0));
    EXPECT_DAMA_ERROR(select_device("cuda:" + std::to_string(torch::cuda::device_count())),
                      "CUDA device");
  } else {
    EXPECT_DAMA_ERROR(select_device("cuda"), "--device: cuda: " + lacking);
    EXPECT_DAMA_ERROR(select_device("cuda:1"), "cuda:1: " + lacking);
  }
}

TEST(Rasterize, CudaTensorsGiveTheCpuImageAndGradients) {
  if (!dama::render::cuda_kernels_built()) GTEST_SKIP() << "built without the CUDA kernels";
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device visible to libtorch";
  const Camera cam = test_camera(61, 47);
  SceneSpec spec;
  spec.channels = 5;
  const Splats cpu = random_splats(spec, cam);
  auto on = [](const at::Tensor& t, at::Device d) { return t.detach().to(d).requires_grad_(true); };
  const at::Device gpu(at::kCUDA);
  Splats dev{on(cpu.means, gpu), on(cpu.quats, gpu), on(cpu.scales, gpu), on(cpu.opacities, gpu),
             on(cpu.features, gpu)};
  Splats host{on(cpu.means, at::kCPU), on(cpu.quats, at::kCPU), on(cpu.scales, at::kCPU),
              on(cpu.opacities, at::kCPU), on(cpu.features, at::kCPU)};
  const RasterSettings st = settings_with_background(5, at::kFloat);
  const RenderResult a = dama::render::rasterize(host, cam, st);
  const RenderResult b = dama::render::rasterize(dev, cam, st);
  const auto weights = at::rand({61, 47, 5});
  for (const RenderResult* r : {&a, &b}) {
    const auto w = weights.to(r->features.device());
    ((r->features * w).sum() + r->alpha.sum() + r->depth.sum() + r->normals.sum()).backward();
  }
  auto near = [](const at::Tensor& x, const at::Tensor& y, double rel) {
    const auto yc = y.detach().cpu();
    return (x.detach().cpu() - yc).abs().max().item<double>() <=
           rel * std::max(1.0, yc.abs().max().item<double>());
  };
  EXPECT_TRUE(near(b.features, a.features, 1e-5));
  EXPECT_TRUE(near(b.alpha, a.alpha, 1e-5));
  EXPECT_TRUE(near(b.depth, a.depth, 1e-5));
  EXPECT_TRUE(near(b.normals, a.normals, 1e-5));
  EXPECT_TRUE(near(b.median_depth, a.median_depth, 1e-5));
  EXPECT_TRUE(near(dev.means.grad(), host.means.grad(), 1e-4));
  EXPECT_TRUE(near(dev.quats.grad(), host.quats.grad(), 1e-4));
  EXPECT_TRUE(near(dev.scales.grad(), host.scales.grad(), 1e-4));
  EXPECT_TRUE(near(dev.opacities.grad(), host.opacities.grad(), 1e-4));
  EXPECT_TRUE(near(dev.features.grad(), host.features.grad(), 1e-4));
}

// The scalar per-pixel rules of render/cpu/pixel_math.h (what the CUDA kernels run, one pixel
// per thread) against the CPU's SIMD tile kernels: ray–splat evaluations bit for bit, whole
// images bit for bit, and gradients (summed per splat in another order) to float rounding.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "cuda/kernel_runs.h"
#include "dama/render/cpu/lanes.h"
#include "dama/render/cpu/pixel_math.h"

namespace {

using namespace dama::cuda_checks;
using dama::render::cpu::Pack;
using dama::render::cpu::ProjectedSplat;
using dama::render::cpu::Slot;

Scene test_scene(int count, uint64_t seed, int channels = 3) {
  RandomSpec spec;
  spec.count = count;
  spec.seed = seed;
  spec.channels = channels;
  return random_scene(spec, {0.3, -0.2, 3.0});
}

CameraParams test_camera(int w, int h) {
  return look_at({0.3, -0.2, 3.0}, {0, 0, 0}, 50, w, h, 0.13, -0.07);
}

std::vector<ProjectedSplat<float>> visible_projections(const Scene& s, const CameraParams& cam) {
  std::vector<ProjectedSplat<float>> projected(s.count());
  std::vector<uint8_t> visible(s.count());
  cpu::project(inputs_of(s), cam, projected.data(), visible.data());
  std::vector<ProjectedSplat<float>> out;
  for (int64_t i = 0; i < s.count(); ++i) {
    if (visible[i]) out.push_back(projected[i]);
  }
  return out;
}

TEST(PixelMath, EvaluationMatchesTheSimdLanesBitForBit) {
  using P = Pack<float, 16>;
  const Scene scene = test_scene(400, 21);
  const CameraParams cam = test_camera(64, 48);
  int compared = 0, drawn = 0;
  for (const auto& s : visible_projections(scene, cam)) {
    for (int row = s.rect[1]; row <= s.rect[3]; ++row) {
      const auto setup = cpu::make_row_setup(s, float(row) + 0.5f);
      for (int c0 = s.rect[0]; c0 <= s.rect[2]; c0 += P::kLanes) {
        const auto lanes = cpu::eval_lanes<P>(s, setup, cpu::column_offsets<P>(s, c0));
        for (int j = 0; j < P::kLanes && c0 + j <= s.rect[2]; ++j) {
          const auto e = cpu::eval_pixel(s, setup, cpu::column_offset(s, c0 + j));
          ASSERT_EQ(e.alpha, lanes.alpha[j]) << "splat at depth " << s.depth << ", col " << c0 + j;
          if (e.alpha > 0) {
            ASSERT_EQ(e.z, lanes.z[j]);
            ASSERT_EQ(e.G, lanes.G[j]);
            ASSERT_EQ(e.lowpass, lanes.lowpass[j] != 0);
            ASSERT_EQ(e.clamped, lanes.clamped[j] != 0);
            ++drawn;
          }
          ++compared;
        }
      }
    }
  }
  EXPECT_GT(drawn, 1000);
  EXPECT_GT(compared, drawn);
}

TEST(PixelMath, ExponentialMatchesTheSimdPolynomial) {
  using P = Pack<float, 16>;
  for (float x = -87.f; x <= 0.f; x += 0.0137f) {
    const auto v = cpu::exp_nonpositive<P>(cpu::broadcast<P>(x));
    ASSERT_EQ(cpu::exp_nonpositive_scalar(x), v[0]) << x;
    ASSERT_NEAR(cpu::exp_nonpositive_scalar(x), std::exp(x), 2e-7 * std::exp(x) + 1e-38) << x;
  }
}

// The CUDA kernels' algorithm, one pixel at a time on the host: every pixel walks its tile's list
// front to back (blend_splat), then back to front (unblend_splat) adding into per-splat slots in
// double, which the projection VJP turns into gradients.
Run run_pixel_by_pixel(const Scene& s, const CameraParams& cam, const Cotangents& cot) {
  Run r;
  size_outputs(r, s, cam);
  const auto in = inputs_of(s);
  const int64_t n = s.count();
  const int C = s.channels;
  const cpu::TileGrid grid = cpu::make_tile_grid(cam.width, cam.height, 16);
  std::vector<ProjectedSplat<float>> projected(n);
  std::vector<uint8_t> visible(n);
  cpu::project(in, cam, projected.data(), visible.data());
  std::vector<int32_t> order(n), entry_base(n + 1);
  r.visible = cpu::sort_and_count(projected.data(), visible.data(), n, grid, order.data(),
                                  entry_base.data(), &r.entries);
  std::vector<int32_t> tile_offset(grid.count() + 1), tile_splats(r.entries), tile_entry(r.entries);
  cpu::fill_tiles(projected.data(), order.data(), entry_base.data(), r.visible, grid,
                  tile_offset.data(), tile_splats.data(), tile_entry.data());
  const int G = Slot::size(C);
  std::vector<double> slots(static_cast<size_t>(n) * G, 0.0);
  std::vector<float> pixel_slot(G);
  for (int row = 0; row < cam.height; ++row) {
    for (int col = 0; col < cam.width; ++col) {
      const int64_t tile = (row / 16) * grid.tiles_x + col / 16;
      const int32_t begin = tile_offset[tile], end = tile_offset[tile + 1];
      const int64_t g = static_cast<int64_t>(row) * cam.width + col;
      cpu::PixelForward<float> px;
      std::vector<float> acc(C, 0.f);
      for (int32_t pos = begin; pos < end && !px.done; ++pos) {
        const int32_t id = tile_splats[pos];
        cpu::blend_splat(projected[id], &s.features[id * C], C, col, row, pos - begin + 1, px,
                         acc.data());
      }
      std::copy(acc.begin(), acc.end(), r.features.begin() + g * C);
      std::copy(px.normal, px.normal + 3, r.normals.begin() + g * 3);
      r.alpha[g] = 1 - px.T;
      r.final_T[g] = px.T;
      r.depth[g] = px.depth;
      r.median[g] = px.median;
      r.last[g] = px.last;

      cpu::PixelBackward<float> pb{px.T, 0.f, px.T, px.last, cot.alpha[g], cot.depth[g], {}};
      std::copy(&cot.normals[g * 3], &cot.normals[g * 3] + 3, pb.g_normal);
      for (int32_t k = px.last - 1; k >= 0; --k) {
        const int32_t id = tile_splats[begin + k];
        std::fill(pixel_slot.begin(), pixel_slot.end(), 0.f);
        if (cpu::unblend_splat(projected[id], &s.features[id * C], C, col, row, k, pb,
                               &cot.features[g * C], pixel_slot.data())) {
          for (int m = 0; m < G; ++m) slots[id * G + m] += pixel_slot[m];
        }
      }
    }
  }
  for (int64_t i = 0; i < n; ++i) {
    if (!visible[i]) continue;
    double mean[3], quat[4], scale[2];
    for (int j = 0; j < 3; ++j) mean[j] = s.means[3 * i + j];
    for (int j = 0; j < 4; ++j) quat[j] = s.quats[4 * i + j];
    for (int j = 0; j < 2; ++j) scale[j] = s.scales[2 * i + j];
    cpu::SplatGeometry geo;
    cpu::splat_geometry(mean, quat, scale, cam, &geo);
    const double centre[2] = {projected[i].centre[0], projected[i].centre[1]};
    cpu::SplatGrads out;
    cpu::splat_vjp(geo, scale, s.opacities[i], centre, &slots[i * G], cam, &out);
    for (int j = 0; j < 3; ++j) r.d_means[3 * i + j] = static_cast<float>(out.mean[j]);
    for (int j = 0; j < 4; ++j) r.d_quats[4 * i + j] = static_cast<float>(out.quat[j]);
    for (int j = 0; j < 2; ++j) r.d_scales[2 * i + j] = static_cast<float>(out.scale[j]);
    r.d_opacities[i] = static_cast<float>(out.opacity);
    for (int j = 0; j < C; ++j) {
      r.d_features[i * C + j] = static_cast<float>(slots[i * G + Slot::kFeatures + j]);
    }
  }
  return r;
}

void expect_same_render(const Scene& scene, const CameraParams& cam) {
  const Cotangents cot = random_cotangents(cam, scene.channels, 3);
  const Run ref = run_cpu(scene, cam, cot);
  const Run got = run_pixel_by_pixel(scene, cam, cot);
  EXPECT_EQ(got.features, ref.features);
  EXPECT_EQ(got.alpha, ref.alpha);
  EXPECT_EQ(got.depth, ref.depth);
  EXPECT_EQ(got.normals, ref.normals);
  EXPECT_EQ(got.median, ref.median);
  EXPECT_EQ(got.last, ref.last);
  EXPECT_LT(scale_error(got.d_means, ref.d_means), 1e-5);
  EXPECT_LT(scale_error(got.d_quats, ref.d_quats), 1e-5);
  EXPECT_LT(scale_error(got.d_scales, ref.d_scales), 1e-5);
  EXPECT_LT(scale_error(got.d_opacities, ref.d_opacities), 1e-5);
  EXPECT_LT(scale_error(got.d_features, ref.d_features), 1e-5);
  const auto max_abs = [](const std::vector<float>& v) {
    double m = 0;
    for (float x : v) m = std::max(m, std::fabs(double(x)));
    return m;
  };
  EXPECT_GT(max_abs(ref.d_means), 0);  // the scene has gradients to compare
}

TEST(PixelMath, PixelByPixelRenderMatchesTheTileKernels) {
  expect_same_render(test_scene(600, 22), test_camera(70, 45));
}

TEST(PixelMath, PixelByPixelRenderMatchesForOpaqueLayersAndManyChannels) {
  RandomSpec opaque;
  opaque.count = 1500;
  opaque.opacity_lo = 0.9;
  opaque.opacity_hi = 0.999;
  opaque.channels = 7;
  opaque.seed = 23;
  expect_same_render(random_scene(opaque, {0.3, -0.2, 3.0}), test_camera(48, 40));
}

TEST(PixelMath, PixelByPixelRenderMatchesOnTheBodyScene) {
  expect_same_render(body_scene(3000), look_at({0.4, 1.0, 2.0}, {0, 0.9, 0}, 50, 64, 64));
}

TEST(PixelMath, PixelByPixelRenderMatchesWhenAntiAliased) {
  CameraParams cam = look_at({0.4, 1.0, 2.0}, {0, 0.9, 0}, 50, 64, 64);
  cam.antialias_variance = 3.0 / 8;
  expect_same_render(body_scene(3000), cam);
}

}  // namespace

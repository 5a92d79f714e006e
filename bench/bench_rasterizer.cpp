// render::rasterize forward and forward+backward timings.
// Scenes: opaque surfels (one per face, o = 0.999) tiling a closed body-like surface (a union of
// ellipsoids with about the requested face count, 1.75 m tall, seen from 2 m), and random
// semi-transparent splats in the same volume.
// Run: build/bench/bench_rasterizer (see docs/rasterizer.md for the table).
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "dama/core/rng.h"
#include "dama/geometry/camera.h"
#include "dama/render/rasterize.h"

namespace {

using dama::geometry::Vec3;

struct Ellipsoid {
  Vec3 centre;
  Vec3 radii;
};

// A standing figure: torso, pelvis, neck, head, arms, hands, legs, feet.
std::vector<Ellipsoid> body_parts() {
  std::vector<Ellipsoid> parts = {{{0, 1.22, 0}, {0.17, 0.28, 0.11}},
                                  {{0, 0.93, 0}, {0.16, 0.13, 0.10}},
                                  {{0, 1.48, 0}, {0.055, 0.07, 0.055}},
                                  {{0, 1.63, 0.01}, {0.09, 0.12, 0.10}}};
  for (double side : {-1.0, 1.0}) {
    parts.push_back({{side * 0.23, 1.27, 0}, {0.045, 0.16, 0.045}});     // upper arm
    parts.push_back({{side * 0.25, 0.98, 0.02}, {0.04, 0.14, 0.04}});    // forearm
    parts.push_back({{side * 0.26, 0.79, 0.03}, {0.025, 0.07, 0.045}});  // hand
    parts.push_back({{side * 0.09, 0.64, 0}, {0.075, 0.22, 0.075}});     // thigh
    parts.push_back({{side * 0.09, 0.27, 0}, {0.055, 0.19, 0.055}});     // calf
    parts.push_back({{side * 0.09, 0.04, 0.05}, {0.045, 0.035, 0.11}});  // foot
  }
  return parts;
}

double ellipsoid_area(const Vec3& r) {  // Knud Thomsen's approximation
  const double p = 1.6075;
  const double a = std::pow(r.x, p), b = std::pow(r.y, p), c = std::pow(r.z, p);
  return 4 * M_PI * std::pow((a * b + a * c + b * c) / 3, 1 / p);
}

// Unit quaternion (w,x,y,z) of the rotation with columns a, b, c.
std::array<double, 4> quat_from_axes(Vec3 a, Vec3 b, Vec3 c) {
  const double m00 = a.x, m10 = a.y, m20 = a.z, m01 = b.x, m11 = b.y, m21 = b.z, m02 = c.x,
               m12 = c.y, m22 = c.z;
  const double tr = m00 + m11 + m22;
  if (tr > 0) {
    const double s = 2 * std::sqrt(1 + tr);
    return {s / 4, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s};
  }
  if (m00 > m11 && m00 > m22) {
    const double s = 2 * std::sqrt(1 + m00 - m11 - m22);
    return {(m21 - m12) / s, s / 4, (m01 + m10) / s, (m02 + m20) / s};
  }
  if (m11 > m22) {
    const double s = 2 * std::sqrt(1 + m11 - m00 - m22);
    return {(m02 - m20) / s, (m01 + m10) / s, s / 4, (m12 + m21) / s};
  }
  const double s = 2 * std::sqrt(1 + m22 - m00 - m11);
  return {(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, s / 4};
}

struct SplatData {
  std::vector<float> means, quats, scales, opacities, features;
  void push(Vec3 p, const std::array<double, 4>& q, double su, double sv, double o, Vec3 rgb) {
    means.insert(means.end(), {float(p.x), float(p.y), float(p.z)});
    for (double v : q) quats.push_back(float(v));
    scales.insert(scales.end(), {float(su), float(sv)});
    opacities.push_back(float(o));
    features.insert(features.end(), {float(rgb.x), float(rgb.y), float(rgb.z)});
  }
  dama::render::Splats tensors() const {
    const int64_t n = static_cast<int64_t>(opacities.size());
    auto t = [](const std::vector<float>& v, std::vector<int64_t> shape) {
      return at::tensor(v).view(shape).clone();
    };
    return {t(means, {n, 3}), t(quats, {n, 4}), t(scales, {n, 2}), t(opacities, {n}),
            t(features, {n, 3})};
  }
};

// One surfel per face of UV-sphere tessellated ellipsoids, faces shared out by surface area.
// Surfel frame = face frame (first axis along v1 − v0, third = face normal), scales = half the
// face's extents in that frame.
dama::render::Splats body_surfels(int64_t faces) {
  const auto parts = body_parts();
  double total_area = 0;
  for (const auto& e : parts) total_area += ellipsoid_area(e.radii);
  SplatData data;
  dama::Rng rng(7);
  for (const auto& e : parts) {
    const double share = faces * ellipsoid_area(e.radii) / total_area;
    const int rings = std::max(3, static_cast<int>(std::lround(std::sqrt(share / 4) + 0.5)));
    const int segments = std::max(3, static_cast<int>(std::lround(share / (2.0 * (rings - 1)))));
    auto vertex = [&](int ring, int seg) {
      const double th = M_PI * ring / rings, ph = 2 * M_PI * seg / segments;
      return e.centre + Vec3{e.radii.x * std::sin(th) * std::cos(ph), e.radii.y * std::cos(th),
                             e.radii.z * std::sin(th) * std::sin(ph)};
    };
    const Vec3 colour{rng.uniform(0.2, 0.9), rng.uniform(0.2, 0.9), rng.uniform(0.2, 0.9)};
    auto add_face = [&](Vec3 a, Vec3 b, Vec3 c) {
      using namespace dama::geometry;
      const Vec3 n = normalized(cross(b - a, c - a));
      const Vec3 t = normalized(b - a);
      const Vec3 s = cross(n, t);
      const Vec3 centre = (1.0 / 3.0) * (a + b + c);
      double lo_t = 1e9, hi_t = -1e9, lo_s = 1e9, hi_s = -1e9;
      for (const Vec3& v : {a, b, c}) {
        lo_t = std::min(lo_t, dot(v - centre, t));
        hi_t = std::max(hi_t, dot(v - centre, t));
        lo_s = std::min(lo_s, dot(v - centre, s));
        hi_s = std::max(hi_s, dot(v - centre, s));
      }
      data.push(centre, quat_from_axes(t, s, n), 0.5 * (hi_t - lo_t), 0.5 * (hi_s - lo_s), 0.999,
                colour);
    };
    for (int r = 0; r < rings; ++r) {
      for (int sg = 0; sg < segments; ++sg) {
        const Vec3 a = vertex(r, sg), b = vertex(r, sg + 1), c = vertex(r + 1, sg),
                   d = vertex(r + 1, sg + 1);
        if (r > 0) add_face(a, b, c);          // the top ring's quads are triangles
        if (r < rings - 1) add_face(b, d, c);  // and so are the bottom ring's
      }
    }
  }
  return data.tensors();
}

dama::render::Splats random_splats(int64_t count) {
  SplatData data;
  dama::Rng rng(11);
  for (int64_t i = 0; i < count; ++i) {
    const Vec3 p{rng.uniform(-0.5, 0.5), rng.uniform(0.05, 1.75), rng.uniform(-0.3, 0.3)};
    const std::array<double, 4> q{rng.normal(), rng.normal(), rng.normal(), rng.normal()};
    data.push(p, q, std::exp(rng.uniform(std::log(0.004), std::log(0.03))),
              std::exp(rng.uniform(std::log(0.004), std::log(0.03))), rng.uniform(0.05, 0.6),
              {rng.uniform(), rng.uniform(), rng.uniform()});
  }
  return data.tensors();
}

struct Scene {
  dama::render::Splats splats;
  dama::geometry::Camera camera;
  dama::render::RasterStats stats;
  at::Tensor cot_features, cot_alpha, cot_depth, cot_normals;
};

const Scene& scene(bool opaque_body, int resolution, int64_t count) {
  static std::map<std::string, Scene> cache;
  const std::string key =
      std::to_string(opaque_body) + "/" + std::to_string(resolution) + "/" + std::to_string(count);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  Scene s;
  s.splats = opaque_body ? body_surfels(count) : random_splats(count);
  s.camera = dama::geometry::look_at({0.3, 1.0, 1.95}, {0, 0.9, 0}, {0, 1, 0}, 48.5, resolution,
                                     resolution);
  s.stats = dama::render::raster_stats(s.splats, s.camera);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  s.cot_features = at::randn({resolution, resolution, 3}, gen);
  s.cot_alpha = at::randn({resolution, resolution, 1}, gen);
  s.cot_depth = at::randn({resolution, resolution, 1}, gen);
  s.cot_normals = at::randn({resolution, resolution, 3}, gen);
  return cache.emplace(key, std::move(s)).first->second;
}

void set_counters(benchmark::State& state, const Scene& s) {
  state.counters["splats"] = static_cast<double>(s.splats.means.size(0));
  state.counters["visible"] = static_cast<double>(s.stats.visible_splats);
  state.counters["evals/s"] = benchmark::Counter(static_cast<double>(s.stats.evaluations),
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Forward(benchmark::State& state, bool opaque_body) {
  const Scene& s = scene(opaque_body, static_cast<int>(state.range(0)), state.range(1));
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    const dama::render::RenderResult r = dama::render::rasterize(s.splats, s.camera);
    benchmark::DoNotOptimize(r.features.data_ptr<float>());
  }
  set_counters(state, s);
}

void BM_ForwardBackward(benchmark::State& state, bool opaque_body) {
  const Scene& s = scene(opaque_body, static_cast<int>(state.range(0)), state.range(1));
  dama::render::Splats leaf;
  leaf.means = s.splats.means.clone().requires_grad_(true);
  leaf.quats = s.splats.quats.clone().requires_grad_(true);
  leaf.scales = s.splats.scales.clone().requires_grad_(true);
  leaf.opacities = s.splats.opacities.clone().requires_grad_(true);
  leaf.features = s.splats.features.clone().requires_grad_(true);
  for (auto _ : state) {
    const dama::render::RenderResult r = dama::render::rasterize(leaf, s.camera);
    const at::Tensor loss = (r.features * s.cot_features).sum() + (r.alpha * s.cot_alpha).sum() +
                            (r.depth * s.cot_depth).sum() + (r.normals * s.cot_normals).sum();
    const auto grads = torch::autograd::grad(
        {loss}, {leaf.means, leaf.quats, leaf.scales, leaf.opacities, leaf.features});
    benchmark::DoNotOptimize(grads[0].data_ptr<float>());
  }
  set_counters(state, s);
}

void body_sizes(benchmark::internal::Benchmark* b) {
  b->Args({256, 20000})->Args({512, 50000})->Args({1024, 200000});
  b->ArgNames({"res", "n"})->Unit(benchmark::kMillisecond)->UseRealTime();
}

void random_sizes(benchmark::internal::Benchmark* b) {
  b->Args({512, 50000})->ArgNames({"res", "n"})->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK_CAPTURE(BM_Forward, body_opaque, true)->Apply(body_sizes);
BENCHMARK_CAPTURE(BM_ForwardBackward, body_opaque, true)->Apply(body_sizes);
BENCHMARK_CAPTURE(BM_Forward, random_transparent, false)->Apply(random_sizes);
BENCHMARK_CAPTURE(BM_ForwardBackward, random_transparent, false)->Apply(random_sizes);

}  // namespace

BENCHMARK_MAIN();

#pragma once
// Scenes for the CUDA kernel checks and benchmark, in plain C++ (no libtorch, no dama library:
// they build on a machine that has only a compiler and nvcc). The random scene mirrors the
// rasterizer tests' SceneSpec (tests/test_render_rasterize.cpp); the body scene mirrors
// bench/bench_rasterizer.cpp's opaque surfels tiling a standing figure.
#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "dama/render/cpu/splat_math.h"

namespace dama::cuda_checks {

using render::cpu::CameraParams;

struct V3 {
  double x, y, z;
};
inline V3 operator-(V3 a, V3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
inline V3 operator+(V3 a, V3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
inline V3 operator*(double s, V3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
inline double dot(V3 a, V3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
inline V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline V3 normalized(V3 a) {
  return (1.0 / std::sqrt(dot(a, a))) * a;
}

// OpenCV camera at `eye` looking at `target` (y down in the image), horizontal field of view in
// degrees, principal point shifted by (shift_x, shift_y) of the image size.
inline CameraParams look_at(V3 eye, V3 target, double fov_x_deg, int width, int height,
                            double shift_x = 0, double shift_y = 0) {
  const V3 f = normalized(target - eye);
  const V3 r = normalized(cross(f, {0, 1, 0}));  // image x
  const V3 d = cross(f, r);                      // image y (down)
  CameraParams c{};
  const V3 rows[3] = {r, d, f};
  for (int i = 0; i < 3; ++i) {
    c.R[3 * i] = rows[i].x;
    c.R[3 * i + 1] = rows[i].y;
    c.R[3 * i + 2] = rows[i].z;
    c.t[i] = -dot(rows[i], eye);
  }
  const double fx = 0.5 * width / std::tan(0.5 * fov_x_deg * M_PI / 180);
  c.K[0] = fx;
  c.K[2] = 0.5 * width + shift_x * width;
  c.K[4] = fx;
  c.K[5] = 0.5 * height + shift_y * height;
  c.K[8] = 1;
  c.width = width;
  c.height = height;
  c.near_plane = 0.01;
  c.far_plane = 1e4;
  return c;
}

// Host arrays of one scene, in the rasterizer's layouts.
struct Scene {
  std::vector<float> means, quats, scales, opacities, features;  // (N,3) (N,4) (N,2) (N) (N,C)
  int channels = 3;
  int64_t count() const { return static_cast<int64_t>(opacities.size()); }
};

// Unit quaternion (w, x, y, z) of the rotation with columns a, b, c (orthonormal, right-handed).
inline std::array<double, 4> quat_from_axes(V3 a, V3 b, V3 c) {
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

inline void push_splat(Scene& s, V3 p, const std::array<double, 4>& q, double su, double sv,
                       double opacity, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0, 1);
  s.means.insert(s.means.end(), {float(p.x), float(p.y), float(p.z)});
  for (double v : q) s.quats.push_back(float(v));
  s.scales.insert(s.scales.end(), {float(su), float(sv)});
  s.opacities.push_back(float(opacity));
  for (int k = 0; k < s.channels; ++k) s.features.push_back(float(unit(rng)));
}

struct RandomSpec {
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

// Random splats around the origin seen from `eye` (arbitrary quaternions, not normalised).
inline Scene random_scene(const RandomSpec& spec, V3 eye) {
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> normal(0, 1);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  Scene s;
  s.channels = spec.channels;
  const V3 forward = normalized(V3{0, 0, 0} - eye);
  for (int i = 0; i < spec.count; ++i) {
    V3 p{uniform(-spec.extent, spec.extent), uniform(-spec.extent, spec.extent) * 0.8,
         uniform(-spec.extent, spec.extent)};
    const double kind = unit(rng);
    if (kind < spec.behind) {
      p = eye + uniform(0.2, 1.0) * (-1.0 * forward) + V3{normal(rng) * 0.3, normal(rng) * 0.3, 0};
    } else if (kind < spec.behind + spec.near_camera) {
      p = eye + uniform(0.0, 0.3) * forward + V3{normal(rng) * 0.05, normal(rng) * 0.05, 0};
    }
    std::array<double, 4> q;
    if (unit(rng) < spec.edge_on) {  // normal almost perpendicular to the view ray
      const V3 ray = normalized(p - eye);
      const V3 a = normalized(cross(ray, {0.3, 1, 0.1}));
      const V3 n = normalized(cross(a, ray) + 0.01 * ray);
      q = quat_from_axes(ray, cross(n, ray), n);
    } else {
      q = {normal(rng), normal(rng), normal(rng), normal(rng)};
      const double scale = uniform(0.5, 2.0);  // not unit: the kernels normalise
      for (double& v : q) v *= scale;
    }
    push_splat(s, p, q, uniform(spec.scale_lo, spec.scale_hi),
               uniform(spec.scale_lo, spec.scale_hi), uniform(spec.opacity_lo, spec.opacity_hi),
               rng);
  }
  return s;
}

// About `count` opaque (o = 0.999) surfels tangent to a standing figure of ellipsoids, 1.75 m
// tall, spaced so that they tile its surface.
inline Scene body_scene(int count, int channels = 3, uint64_t seed = 7) {
  struct Ellipsoid {
    V3 c, r;
  };
  std::vector<Ellipsoid> parts = {{{0, 1.22, 0}, {0.17, 0.28, 0.11}},
                                  {{0, 0.93, 0}, {0.16, 0.13, 0.10}},
                                  {{0, 1.48, 0}, {0.055, 0.07, 0.055}},
                                  {{0, 1.63, 0.01}, {0.09, 0.12, 0.10}}};
  for (double side : {-1.0, 1.0}) {
    parts.push_back({{side * 0.23, 1.27, 0}, {0.045, 0.16, 0.045}});
    parts.push_back({{side * 0.25, 0.98, 0.02}, {0.04, 0.14, 0.04}});
    parts.push_back({{side * 0.26, 0.79, 0.03}, {0.025, 0.07, 0.045}});
    parts.push_back({{side * 0.09, 0.64, 0}, {0.075, 0.22, 0.075}});
    parts.push_back({{side * 0.09, 0.27, 0}, {0.055, 0.19, 0.055}});
    parts.push_back({{side * 0.09, 0.04, 0.05}, {0.045, 0.035, 0.11}});
  }
  auto area = [](V3 r) {  // Knud Thomsen's approximation
    const double p = 1.6075;
    const double a = std::pow(r.x, p), b = std::pow(r.y, p), c = std::pow(r.z, p);
    return 4 * M_PI * std::pow((a * b + a * c + b * c) / 3, 1 / p);
  };
  double total = 0;
  for (const auto& e : parts) total += area(e.r);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  Scene s;
  s.channels = channels;
  const double spacing = std::sqrt(total / count);
  for (const auto& e : parts) {
    const int n = std::max(1, static_cast<int>(std::lround(count * area(e.r) / total)));
    for (int i = 0; i < n; ++i) {
      const V3 dir = normalized({normal(rng), normal(rng), normal(rng)});
      const V3 p = e.c + V3{e.r.x * dir.x, e.r.y * dir.y, e.r.z * dir.z};
      const V3 nrm = normalized({dir.x / e.r.x, dir.y / e.r.y, dir.z / e.r.z});
      const V3 a = normalized(cross(nrm, std::fabs(nrm.y) < 0.9 ? V3{0, 1, 0} : V3{1, 0, 0}));
      push_splat(s, p, quat_from_axes(a, cross(nrm, a), nrm), 0.6 * spacing, 0.6 * spacing, 0.999,
                 rng);
    }
  }
  return s;
}

}  // namespace dama::cuda_checks

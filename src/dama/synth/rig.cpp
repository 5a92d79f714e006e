#include "dama/synth/rig.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "dama/core/error.h"

namespace dama::synth {
namespace {

using geometry::Vec3;
constexpr double kPi = 3.14159265358979323846;

geometry::Camera view_camera(const Vec3& target, double radius, double az_deg, double el_deg,
                             const RigOptions& o, const std::string& name) {
  const double az = az_deg * kPi / 180, el = el_deg * kPi / 180;
  const Vec3 eye = target + Vec3{radius * std::cos(el) * std::sin(az), radius * std::sin(el),
                                 radius * std::cos(el) * std::cos(az)};
  return geometry::look_at(eye, target, {0, 1, 0}, o.fov_x_deg, o.width, o.height, name);
}

bool fits(const std::vector<Vec3>& pts, const geometry::Camera& cam, double margin) {
  const double lo_x = margin * cam.width, hi_x = (1 - margin) * cam.width;
  const double lo_y = margin * cam.height, hi_y = (1 - margin) * cam.height;
  for (const Vec3& p : pts) {
    const Vec3 q = cam.project(p);
    if (!(q.z > 0.05) || q.x < lo_x || q.x > hi_x || q.y < lo_y || q.y > hi_y) return false;
  }
  return true;
}

}  // namespace

Rig make_rig(const at::Tensor& points_in, const RigOptions& o) {
  require(o.train_views >= 1 && o.test_views >= 0, "synth", "need at least one training view");
  require(o.width > 0 && o.height > 0, "--res", "image size must be positive");
  require(o.fov_x_deg > 1 && o.fov_x_deg < 170, "--fov",
          "field of view must be in (1, 170) degrees");
  const at::Tensor pts_t = points_in.to(at::kDouble).contiguous();
  const int64_t N = pts_t.size(0);
  require(N > 0, "synth", "no avatar points to frame");
  const double* p = pts_t.data_ptr<double>();
  std::vector<Vec3> pts;
  const int64_t stride = std::max<int64_t>(1, N / 20000);
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (int64_t i = 0; i < N; ++i) {
    const Vec3 q{p[3 * i], p[3 * i + 1], p[3 * i + 2]};
    lo = {std::min(lo.x, q.x), std::min(lo.y, q.y), std::min(lo.z, q.z)};
    hi = {std::max(hi.x, q.x), std::max(hi.y, q.y), std::max(hi.z, q.z)};
    if (i % stride == 0) pts.push_back(q);
  }
  Rig rig;
  rig.target = 0.5 * (lo + hi);

  std::vector<std::pair<double, double>> angles;  // (azimuth, elevation), training first
  for (int i = 0; i < o.train_views; ++i) angles.push_back({360.0 * i / o.train_views, 0.0});
  for (int k = 1; k <= o.test_views; ++k) {
    const double el =
        (k % 3 == 0) ? 0.0 : (k % 3 == 1 ? o.test_elevation_deg : -o.test_elevation_deg);
    angles.push_back({360.0 * k / (o.test_views + 1), el});
  }

  rig.radius = o.radius;
  if (rig.radius <= 0) {
    // Bisection on the radius: every view must contain the subject with the margin.
    auto all_fit = [&](double r) {
      for (const auto& [az, el] : angles) {
        if (!fits(pts, view_camera(rig.target, r, az, el, o, ""), o.margin)) return false;
      }
      return true;
    };
    double a = o.min_radius, b = std::max(2 * o.min_radius, 4.0);
    if (!all_fit(a)) {
      while (!all_fit(b)) b *= 1.5;
      for (int it = 0; it < 30; ++it) {
        const double m = 0.5 * (a + b);
        (all_fit(m) ? b : a) = m;
      }
      a = b;
    }
    rig.radius = std::ceil(a * 100) / 100;  // round up to centimetres
  }
  for (std::size_t i = 0; i < angles.size(); ++i) {
    const bool train = static_cast<int>(i) < o.train_views;
    const int index = train ? static_cast<int>(i) : static_cast<int>(i) - o.train_views;
    char name[32];
    std::snprintf(name, sizeof name, "%s_%03d", train ? "train" : "test", index);
    RigView view;
    view.camera = view_camera(rig.target, rig.radius, angles[i].first, angles[i].second, o, name);
    view.split = train ? "train" : "test";
    view.azimuth_deg = angles[i].first;
    view.elevation_deg = angles[i].second;
    rig.views.push_back(view);
  }
  return rig;
}

}  // namespace dama::synth

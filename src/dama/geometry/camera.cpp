#include "dama/geometry/camera.h"

#include <ATen/ATen.h>

#include <cmath>

#include "dama/core/error.h"

namespace dama::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

Vec3 Camera::to_camera(Vec3 p) const {
  const auto& m = world_to_camera;
  return {m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3], m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
          m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]};
}

Vec3 Camera::to_world(Vec3 c) const {
  const auto& m = world_to_camera;
  const Vec3 d{c.x - m[3], c.y - m[7], c.z - m[11]};  // Rᵀ (c − t)
  return {m[0] * d.x + m[4] * d.y + m[8] * d.z, m[1] * d.x + m[5] * d.y + m[9] * d.z,
          m[2] * d.x + m[6] * d.y + m[10] * d.z};
}

Vec3 Camera::centre() const {
  return to_world({0, 0, 0});
}

Vec3 Camera::project(Vec3 world) const {
  const Vec3 c = to_camera(world);
  const double px = K[0] * c.x + K[1] * c.y + K[2] * c.z;
  const double py = K[3] * c.x + K[4] * c.y + K[5] * c.z;
  return {px / c.z, py / c.z, c.z};
}

Vec3 Camera::unproject(double x, double y, double depth) const {
  const double yc = (y - K[5]) / K[4];
  const double xc = (x - K[2] - K[1] * yc) / K[0];
  return to_world({xc * depth, yc * depth, depth});
}

at::Tensor Camera::K_tensor() const {
  return at::tensor(std::vector<double>(K.begin(), K.end()), at::kDouble)
      .view({3, 3})
      .to(at::kFloat);
}

at::Tensor Camera::world_to_camera_tensor() const {
  return at::tensor(std::vector<double>(world_to_camera.begin(), world_to_camera.end()),
                    at::kDouble)
      .view({4, 4})
      .to(at::kFloat);
}

void validate_camera(const Camera& cam, const std::string& source) {
  require(cam.width > 0 && cam.height > 0, source, "image size must be positive");
  for (double v : cam.K) require(std::isfinite(v), source, "K has a non-finite value");
  for (double v : cam.world_to_camera) {
    require(std::isfinite(v), source, "world_to_camera has a non-finite value");
  }
  require(cam.K[0] > 0 && cam.K[4] > 0, source, "K must have positive focal lengths");
  require(cam.K[3] == 0 && cam.K[6] == 0 && cam.K[7] == 0 && cam.K[8] == 1, source,
          "K must be upper triangular with K[2][2] = 1");
  const auto& m = cam.world_to_camera;
  require(m[12] == 0 && m[13] == 0 && m[14] == 0 && m[15] == 1, source,
          "world_to_camera's last row must be 0 0 0 1");
  double worst = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double d = 0;
      for (int k = 0; k < 3; ++k) d += m[4 * k + i] * m[4 * k + j];
      worst = std::max(worst, std::abs(d - (i == j ? 1.0 : 0.0)));
    }
  }
  const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                     m[2] * (m[4] * m[9] - m[5] * m[8]);
  require(worst < 1e-4 && det > 0, source,
          "world_to_camera is not a rigid transform (rotation not orthonormal)");
}

Camera look_at(Vec3 eye, Vec3 target, Vec3 up, double fov_x_deg, int width, int height,
               std::string name) {
  const Vec3 z = normalized(target - eye);  // forward
  Vec3 x = normalized(cross(z, up));        // right
  if (norm(x) == 0) x = normalized(cross(z, Vec3{0, 0, 1}));
  const Vec3 y = cross(z, x);  // down: image rows grow against world up
  Camera cam;
  cam.name = std::move(name);
  cam.width = width;
  cam.height = height;
  const double f = 0.5 * width / std::tan(0.5 * fov_x_deg * kPi / 180.0);
  cam.K = {f, 0, 0.5 * width, 0, f, 0.5 * height, 0, 0, 1};
  const Vec3 rows[3] = {x, y, z};
  for (int r = 0; r < 3; ++r) {
    cam.world_to_camera[4 * r + 0] = rows[r].x;
    cam.world_to_camera[4 * r + 1] = rows[r].y;
    cam.world_to_camera[4 * r + 2] = rows[r].z;
    cam.world_to_camera[4 * r + 3] = -dot(rows[r], eye);
  }
  cam.world_to_camera[15] = 1;
  return cam;
}

std::vector<Camera> orbit_cameras(const OrbitSpec& spec) {
  std::vector<Camera> cams;
  const double elev = spec.elevation_deg * kPi / 180.0;
  for (int i = 0; i < spec.count; ++i) {
    const double az = (spec.azimuth_offset_deg + 360.0 * i / spec.count) * kPi / 180.0;
    const Vec3 eye = spec.target + Vec3{spec.radius * std::cos(elev) * std::sin(az),
                                        spec.radius * std::sin(elev),
                                        spec.radius * std::cos(elev) * std::cos(az)};
    char name[64];
    std::snprintf(name, sizeof name, "%s_%03d", spec.name_prefix.c_str(), i);
    cams.push_back(
        look_at(eye, spec.target, {0, 1, 0}, spec.fov_x_deg, spec.width, spec.height, name));
  }
  return cams;
}

}  // namespace dama::geometry

#pragma once
// Pinhole cameras, OpenCV convention (x right, y down, z forward), pixel centres at +0.5:
// the pixel (col j, row i) covers [j, j+1) x [i, i+1) and is sampled at (j+0.5, i+0.5).
#include <ATen/core/Tensor.h>

#include <array>
#include <string>
#include <vector>

#include "dama/geometry/vec.h"

namespace dama::geometry {

struct Camera {
  std::string name;
  int width = 0;
  int height = 0;
  std::array<double, 9> K{};                 // row-major 3x3 intrinsics, pixels
  std::array<double, 16> world_to_camera{};  // row-major 4x4 rigid transform

  double fx() const { return K[0]; }
  double fy() const { return K[4]; }
  double cx() const { return K[2]; }
  double cy() const { return K[5]; }

  Vec3 to_camera(Vec3 world) const;  // world point -> camera frame
  Vec3 to_world(Vec3 camera) const;  // camera-frame point -> world
  Vec3 centre() const;               // camera centre in world
  // World point -> (pixel x, pixel y, camera-space depth z). x, y undefined for z <= 0.
  Vec3 project(Vec3 world) const;
  // Pixel (x, y) at camera-space depth z -> world point.
  Vec3 unproject(double x, double y, double depth) const;

  at::Tensor K_tensor() const;                // (3,3) float32
  at::Tensor world_to_camera_tensor() const;  // (4,4) float32
};

// Throws dama::Error(source, ...) for non-positive sizes, non-finite values, a non-rigid
// rotation (|RᵀR − I| > 1e-4 or det ≠ +1) or malformed intrinsics.
void validate_camera(const Camera& cam, const std::string& source);

// Camera at `eye` looking at `target`; `up` is the world up hint (y up in SMPL-X space).
// Intrinsics from the horizontal field of view, principal point at the image centre.
Camera look_at(Vec3 eye, Vec3 target, Vec3 up, double fov_x_deg, int width, int height,
               std::string name = "");

struct OrbitSpec {
  int count = 20;
  double radius = 1.5;         // metres, distance from the camera centre to the target
  double elevation_deg = 0.0;  // camera height as an angle above the target
  double azimuth_offset_deg = 0.0;
  Vec3 target{0.0, 0.0, 0.0};
  double fov_x_deg = 48.5;
  int width = 512;
  int height = 512;
  std::string name_prefix = "view";
};

// `count` cameras evenly spaced in azimuth on a circle around the y axis through `target`,
// azimuth 0 on +z (the front of a SMPL-X body), looking at the target.
std::vector<Camera> orbit_cameras(const OrbitSpec& spec);

}  // namespace dama::geometry

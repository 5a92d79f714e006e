#pragma once
// The camera rig of a synthetic scene (REFERENCE.md §G, with the distance adapted to the subject):
// training views evenly on a horizontal circle around the subject's centre, test views between
// them at elevations 0 and ±15°.
#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

#include "dama/geometry/camera.h"

namespace dama::synth {

struct RigOptions {
  int train_views = 20;
  int test_views = 12;
  double fov_x_deg = 48.5;
  double radius = 0;  // m; 0: the smallest radius ≥ min_radius at which the subject fits
  double min_radius = 1.5;
  double margin = 0.04;  // fraction of the image kept free on every side (auto radius)
  double test_elevation_deg = 15;
  int width = 512, height = 512;
};

struct RigView {
  geometry::Camera camera;
  std::string split;  // "train" | "test"
  double azimuth_deg = 0, elevation_deg = 0;
};

struct Rig {
  geometry::Vec3 target{};
  double radius = 0;
  std::vector<RigView> views;  // training views first
};

// points: (N,3) float32 posed avatar points (vertices; a subset is enough) — they define the
// target (their bounding-box centre) and, for radius 0, the distance.
// Test view k (1..test_views) sits at azimuth 360·k/(test_views+1) degrees (the authors'
// 13-view circle without its first view) and elevation 0, +e, −e in turn.
Rig make_rig(const at::Tensor& points, const RigOptions& options);

}  // namespace dama::synth

#pragma once
// Zero level set of an implicit function as a closed, consistently oriented triangle mesh
// (marching tetrahedra: each grid cell split into six tetrahedra around its main diagonal, so
// the surface is a 2-manifold without cracks). Plain C++, double precision.
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "dama/geometry/vec.h"

namespace dama::geometry {

// Evaluates the implicit function at n points (xyz: 3n doubles) into out (n doubles);
// negative inside. Called from several threads at once.
using ImplicitBatch = std::function<void(const double* xyz, int64_t n, double* out)>;

struct IsosurfaceOptions {
  Vec3 lo, hi;            // sampling box; the function must be positive on its boundary
  double spacing = 0.01;  // grid spacing
  // Only 8³-cell blocks whose centre value is within lipschitz · (block radius) of zero are
  // sampled in full; the function must change no faster than this.
  double lipschitz = 1.0;
};

struct PlainTriMesh {
  std::vector<Vec3> vertices;
  std::vector<std::array<int64_t, 3>> faces;  // outward: normals point towards positive values
};

PlainTriMesh extract_isosurface(const ImplicitBatch& f, const IsosurfaceOptions& options);

}  // namespace dama::geometry

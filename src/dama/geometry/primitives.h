#pragma once
// Simple closed meshes for tests, fixtures and scenes (outward-oriented, watertight).
#include <ATen/core/Tensor.h>

#include "dama/geometry/trimesh.h"

namespace dama::geometry {

// Icosahedron subdivided `level` times with vertices on the sphere: 20·4^level faces.
TriMesh make_icosphere(int level, double radius = 1.0, double cx = 0, double cy = 0, double cz = 0);
// Axis-aligned box [-hx,hx]×[-hy,hy]×[-hz,hz] with each side split into n×n quads (2 triangles
// each): 12·n² faces.
TriMesh make_box(double hx, double hy, double hz, int n = 1);
// Concatenates meshes (faces re-indexed).
TriMesh concatenate(const TriMesh& a, const TriMesh& b);

}  // namespace dama::geometry

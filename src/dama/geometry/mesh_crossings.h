#pragma once
// Triangle–triangle crossings between two different meshes (a garment and the body, a garment and
// the garment below it), with the rules of find_self_intersections (mesh_checks.h): exact
// contact and coplanar overlap are not reported.
#include <ATen/core/Tensor.h>

#include <cstdint>

namespace dama::geometry {

struct Crossings {
  int64_t count = 0;     // face pairs (one face of each mesh) that cross
  at::Tensor pairs;      // (min(count, max_pairs), 2) int64: face of mesh a, face of mesh b
  int64_t self_a = 0;    // pairs of mesh a's own faces that cross (among the faces tested)
  int64_t self_b = 0;    // the same for mesh b
  bool complete = true;  // false: too many pairs in all, the counts are lower bounds
};

// vertices_*: (V,3) float32/float64; faces_*: (F,3) int64. Only faces whose bounding boxes reach
// the other mesh's bounding box are tested, so self_a and self_b cover those faces only.
Crossings find_crossings(const at::Tensor& vertices_a, const at::Tensor& faces_a,
                         const at::Tensor& vertices_b, const at::Tensor& faces_b,
                         int64_t max_pairs = 1000);

}  // namespace dama::geometry

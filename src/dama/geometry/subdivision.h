#pragma once
// One level of midpoint (1→4) subdivision. The V old vertices keep their ids; new vertex V + e
// is the midpoint of edge e = (a, b). Child faces 4f .. 4f+3 of parent face f = (v0, v1, v2)
// with midpoints m01, m12, m20 are (v0, m01, m20), (v1, m12, m01), (v2, m20, m12),
// (m01, m12, m20); they keep the parent's orientation.
//
// Per-vertex data of any kind (skinning weights, blend shapes, colours) is carried with
// `interpolate`: old rows are copied, new rows are the mean of their two parents' rows, so
// anything linear in the vertices (blend shapes) commutes exactly with subdivision.
#include <ATen/core/Tensor.h>

#include <cstdint>

namespace dama::geometry {

struct Subdivision {
  at::Tensor vertices;        // (V+E,3) float32
  at::Tensor faces;           // (4F,3) int64
  at::Tensor face_parent;     // (4F) int64: child face → parent face (= child / 4)
  at::Tensor vertex_parents;  // (V+E,2) int64: both parents of each vertex (a, a for old ones)
  int64_t num_old_vertices = 0;

  // (V, ...) → (V+E, ...): copies old rows, averages the two parents for new rows (integer
  // data: new rows take the first parent's value).
  at::Tensor interpolate(const at::Tensor& per_vertex) const;
  // (F, ...) → (4F, ...): each child takes its parent's row.
  at::Tensor carry_faces(const at::Tensor& per_face) const;
  // Sparse (V+E, V) float32 matrix P with new = P · old (COO, coalesced).
  at::Tensor interpolation_matrix() const;
};

// vertices: (V,3) float32; faces: (F,3) int64.
Subdivision subdivide_midpoint(const at::Tensor& vertices, const at::Tensor& faces);

}  // namespace dama::geometry

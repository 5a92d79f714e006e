#include "dama/geometry/subdivision.h"

#include <ATen/ATen.h>

#include <vector>

#include "dama/geometry/trimesh.h"

namespace dama::geometry {

Subdivision subdivide_midpoint(const at::Tensor& vertices, const at::Tensor& faces_in) {
  const at::Tensor faces = faces_in.to(at::kCPU, at::kLong).contiguous();
  const EdgeTopology topo = edge_topology(faces);
  const int64_t V = vertices.size(0);
  const int64_t F = faces.size(0);

  Subdivision out;
  out.num_old_vertices = V;
  const at::Tensor self = at::arange(V, at::kLong).unsqueeze(1).expand({V, 2});
  out.vertex_parents = at::cat({self, topo.edges}, 0).contiguous();

  const int64_t* f = faces.data_ptr<int64_t>();
  const int64_t* fe = topo.face_edges.data_ptr<int64_t>();
  std::vector<int64_t> child(static_cast<size_t>(12 * F));
  for (int64_t i = 0; i < F; ++i) {
    const int64_t v0 = f[3 * i], v1 = f[3 * i + 1], v2 = f[3 * i + 2];
    const int64_t m01 = V + fe[3 * i], m12 = V + fe[3 * i + 1], m20 = V + fe[3 * i + 2];
    const int64_t rows[4][3] = {{v0, m01, m20}, {v1, m12, m01}, {v2, m20, m12}, {m01, m12, m20}};
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 3; ++c) child[12 * i + 3 * r + c] = rows[r][c];
    }
  }
  out.faces = at::tensor(child, at::kLong).view({4 * F, 3}).clone();
  out.face_parent = at::arange(F, at::kLong).repeat_interleave(4);
  out.vertices = out.interpolate(vertices);
  return out;
}

at::Tensor Subdivision::interpolate(const at::Tensor& per_vertex) const {
  const at::Tensor parents = vertex_parents.to(per_vertex.device());
  const at::Tensor a = per_vertex.index_select(0, parents.select(1, 0));
  const at::Tensor b = per_vertex.index_select(0, parents.select(1, 1));
  if (!at::isFloatingType(per_vertex.scalar_type())) {
    return at::cat({per_vertex, a.narrow(0, num_old_vertices, a.size(0) - num_old_vertices)}, 0);
  }
  // Old rows exactly as they were (a == b there), new rows the midpoint.
  return at::cat({per_vertex, 0.5 * (a.narrow(0, num_old_vertices, a.size(0) - num_old_vertices) +
                                     b.narrow(0, num_old_vertices, b.size(0) - num_old_vertices))},
                 0);
}

at::Tensor Subdivision::carry_faces(const at::Tensor& per_face) const {
  return per_face.index_select(0, face_parent.to(per_face.device()));
}

at::Tensor Subdivision::interpolation_matrix() const {
  const int64_t N = vertex_parents.size(0);
  const at::Tensor rows = at::arange(N, at::kLong).repeat_interleave(2);
  const at::Tensor cols = vertex_parents.reshape({-1});
  const at::Tensor vals = at::full({2 * N}, 0.5f, at::kFloat);
  return at::sparse_coo_tensor(at::stack({rows, cols}), vals, {N, num_old_vertices}).coalesce();
}

}  // namespace dama::geometry

#pragma once
// Distances from points to a triangle mesh: closest points (any mesh) and exact signed
// distance to a closed, consistently oriented manifold mesh (nearest triangle + angle-weighted
// pseudo-normals, Bærentzen & Aanæs 2005). Computed in double precision over a BVH,
// multi-threaded over queries (at::parallel_for).
#include <ATen/core/Tensor.h>

#include <memory>

namespace dama::geometry {

struct ClosestPoints {
  at::Tensor points;       // (Q,3) closest surface points
  at::Tensor faces;        // (Q) int64 face of each closest point
  at::Tensor barycentric;  // (Q,3) weights of the face's three vertices
  at::Tensor distances;    // (Q) unsigned Euclidean distances
};

class MeshDistance {
 public:
  // vertices: (V,3) float32/float64; faces: (F,3) int64. Both are copied.
  MeshDistance(const at::Tensor& vertices, const at::Tensor& faces);
  ~MeshDistance();
  MeshDistance(MeshDistance&&) noexcept;
  MeshDistance& operator=(MeshDistance&&) noexcept;

  // queries: (Q,3). Outputs in the queries' floating dtype (float32 unless float64).
  ClosestPoints closest_points(const at::Tensor& queries) const;
  // Unsigned distances (Q).
  at::Tensor distance(const at::Tensor& queries) const;
  // Signed distances (Q): negative inside, positive outside. Exact (up to double rounding)
  // when the mesh is closed, edge-manifold and consistently oriented outwards; the sign is
  // meaningless otherwise (see mesh_checks.h, is_watertight()).
  at::Tensor signed_distance(const at::Tensor& queries) const;
  // Ray parameters (Q) of the first crossing of origins + t·directions with the mesh, either
  // side, for t in (0, t_max]; NaN where a ray meets nothing. origins, directions: (Q,3).
  at::Tensor ray_hits(const at::Tensor& origins, const at::Tensor& directions, double t_max) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dama::geometry

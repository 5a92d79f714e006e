#pragma once
// δ_min: the smallest normal offset per (subdivided) face that keeps its Gaussians outside the
// body under the paper's penetration metric, d = (μ − c_K)·n_K with K the coarse body face whose
// centre is nearest to μ. A point on a flat face of a convex region sits below the planes of the
// neighbouring faces (the chord lies under the curved surface), which is why a plain positive
// offset still measures as a small penetration rate; lifting each face by this bound removes it.
//
// The metric is piecewise affine on a face: inside the region where one coarse centre is the
// nearest it is the signed distance to that face's plane. The bound is therefore evaluated at the
// vertices of every such region (the triangle clipped by the bisector planes of the candidate
// centres: the coarse faces in the 2-ring of the face's coarse parent that can be nearest), with
// the nearest centre re-checked at the offset point, plus a margin. It depends on the posed
// vertices only and is recomputed for every pose (animation, transfer).
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

namespace dama::model {

struct OffsetBoundTopology {
  at::Tensor coarse_faces;                 // (Fc,3) int64
  at::Tensor fine_faces;                   // (Ff,3) int64
  at::Tensor fine_to_coarse;               // (Ff) int64
  std::vector<std::int64_t> ring_offsets;  // (Fc+1) CSR over coarse faces
  std::vector<std::int64_t> ring_faces;    // 2-ring coarse faces (including the face itself)
};

// coarse_faces (Fc,3), fine_faces (Ff,3), fine_to_coarse (Ff); pass the same mesh twice with an
// identity map when the body is not subdivided.
OffsetBoundTopology make_offset_bound_topology(const at::Tensor& coarse_faces,
                                               const at::Tensor& fine_faces,
                                               const at::Tensor& fine_to_coarse);

// fine_vertices (Vf,3), fine_vertex_normals (Vf,3) unit, coarse_vertices (Vc,3), all float32
// → (Ff) float32 δ_min ≥ 0. margin: the signed distance required at every sample point (metres).
at::Tensor min_offsets(const OffsetBoundTopology& topo, const at::Tensor& fine_vertices,
                       const at::Tensor& fine_vertex_normals, const at::Tensor& coarse_vertices,
                       float margin = 2e-5f);

}  // namespace dama::model

#include "dama/model/clearance.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/trimesh.h"

namespace dama::model {

at::Tensor body_clearance(const at::Tensor& points, const at::Tensor& coarse_vertices,
                          const at::Tensor& coarse_faces) {
  at::NoGradGuard no_grad;
  const auto v = coarse_vertices.detach().to(at::kFloat).contiguous();
  const auto p = points.detach().to(at::kFloat).contiguous();
  const auto centres = geometry::face_centres(v, coarse_faces);
  const auto normals = geometry::face_normals(v, coarse_faces);
  const auto k = geometry::PointIndex(centres).nearest(p);
  const auto paper = ((p.to(at::kDouble) - centres.index_select(0, k).to(at::kDouble)) *
                      normals.index_select(0, k).to(at::kDouble))
                         .sum(1);
  const geometry::MeshDistance exact(v.to(at::kDouble), coarse_faces);
  return at::minimum(paper, exact.signed_distance(p.to(at::kDouble)));
}

std::int64_t lower_into_clearance(AnchoredGaussians& g, const AnchorSurface& s,
                                  const at::Tensor& coarse_vertices, const at::Tensor& coarse_faces,
                                  double margin, int rounds) {
  at::NoGradGuard no_grad;
  if (g.size() == 0 || g.mean_param != MeanParam::kPositive) return 0;
  auto inside = body_clearance(means(g, s), coarse_vertices, coarse_faces) < margin;
  const std::int64_t lowered = inside.sum().item<std::int64_t>();
  const float lowest_raw = -10.f;
  for (int r = 0; r <= rounds && inside.any().item<bool>(); ++r) {
    const auto idx = inside.nonzero().view(-1);
    const auto free = at::softplus(g.offset_raw.index_select(0, idx));
    const auto raw = r < rounds ? at::log(at::expm1(0.5 * free)).clamp_min(lowest_raw)
                                : at::full_like(free, lowest_raw);
    g.offset_raw = g.offset_raw.detach().index_copy(0, idx, raw);
    inside = body_clearance(means(g, s), coarse_vertices, coarse_faces) < margin;
  }
  return lowered;
}

std::int64_t drop_inside_the_body(AnchoredGaussians& g, const AnchorSurface& s,
                                  const at::Tensor& coarse_vertices, const at::Tensor& coarse_faces,
                                  double margin) {
  at::NoGradGuard no_grad;
  if (g.size() == 0 || g.mean_param != MeanParam::kPositive) return 0;
  const auto inside = body_clearance(means(g, s), coarse_vertices, coarse_faces) < margin;
  const std::int64_t dropped = inside.sum().item<std::int64_t>();
  if (dropped > 0) g = select_gaussians(g, at::logical_not(inside).nonzero().view(-1));
  return dropped;
}

std::int64_t halve_offsets_on_faces(AnchoredGaussians& g, const at::Tensor& faces) {
  at::NoGradGuard no_grad;
  if (g.size() == 0 || g.mean_param != MeanParam::kPositive) return 0;
  const auto idx = faces.index_select(0, g.face_id).nonzero().view(-1);
  if (idx.numel() == 0) return 0;
  const auto free = at::softplus(g.offset_raw.index_select(0, idx));
  g.offset_raw =
      g.offset_raw.detach().index_copy(0, idx, at::log(at::expm1(0.5 * free)).clamp_min(-10.f));
  return idx.numel();
}

}  // namespace dama::model

// Stage 2: topology-aware refinement of the lifted labels on the anchor mesh's face graph.
#include <ATen/ATen.h>

#include "dama/core/log.h"
#include "dama/geometry/trimesh.h"
#include "dama/recon/label_refinement.h"
#include "dama/recon/stages.h"

namespace dama::recon {
namespace {

FaceGraph to_face_graph(const geometry::FaceAdjacency& adjacency) {
  const auto offsets = adjacency.offsets.contiguous();
  const auto neighbours = adjacency.neighbours.contiguous();
  FaceGraph g;
  g.offsets.assign(offsets.data_ptr<std::int64_t>(),
                   offsets.data_ptr<std::int64_t>() + offsets.numel());
  g.neighbours.assign(neighbours.data_ptr<std::int64_t>(),
                      neighbours.data_ptr<std::int64_t>() + neighbours.numel());
  return g;
}

}  // namespace

std::int64_t refine_face_labels(const StageContext& ctx, const Stage2Config& cfg,
                                LiftedLabels& lifted) {
  if (!cfg.enabled) {
    log_info("stage 2: label refinement disabled");
    return 0;
  }
  const auto& s = ctx.posed.surface;
  const auto extent = (s.vertices.amax(0) - s.vertices.amin(0)).max().item<double>();
  const double min_area = cfg.area_threshold * extent * extent;
  const auto areas_t = geometry::face_areas(s.vertices, s.faces).to(at::kDouble).contiguous();
  const std::vector<double> areas(areas_t.data_ptr<double>(),
                                  areas_t.data_ptr<double>() + areas_t.numel());
  const auto labels_t = lifted.face_labels.to(at::kLong).contiguous();
  std::vector<std::int64_t> labels(labels_t.data_ptr<std::int64_t>(),
                                   labels_t.data_ptr<std::int64_t>() + labels_t.numel());
  const auto stats =
      refine_labels(to_face_graph(geometry::face_adjacency(s.faces)), areas, min_area, labels);
  lifted.face_labels = at::tensor(labels, at::kLong);
  // Project the cleaned labels back onto the Gaussians (one per face): confident logits.
  lifted.gaussians.features =
      at::one_hot(lifted.face_labels - 1, lifted.gaussians.features.size(1)).to(at::kFloat) * 10.f -
      5.f;
  log_info("stage 2: ", stats.components_before, " label components -> ", stats.components_after,
           " (", stats.relabelled_components, " relabelled, ", stats.relabelled_faces,
           " faces; threshold ", min_area * 1e4, " cm^2)");
  return stats.relabelled_faces;
}

}  // namespace dama::recon

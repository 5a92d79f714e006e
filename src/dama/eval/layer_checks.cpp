#include "dama/eval/layer_checks.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <sstream>

namespace dama::eval {
namespace {

// Height of each Gaussian above its face's plane: (N).
at::Tensor face_heights(const model::AnchoredGaussians& g, const model::AnchorSurface& s) {
  const at::Tensor mu = model::means(g, s);
  const at::Tensor q = s.face_quats.index_select(0, g.face_id);
  // Face normal = third axis of the face frame: R(q)·e_z.
  const at::Tensor w = q.select(1, 0), x = q.select(1, 1), y = q.select(1, 2), z = q.select(1, 3);
  const at::Tensor n =
      at::stack({2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)}, 1);
  return ((mu - s.face_centres.index_select(0, g.face_id)) * n).sum(1);
}

double percent(std::int64_t part, std::int64_t whole) {
  return whole > 0 ? 100.0 * static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

}  // namespace

std::vector<LayerOrderCheck> check_layer_order(const avatar::LayeredAvatar& avatar,
                                               const model::AnchorSurface& s) {
  at::NoGradGuard no_grad;
  const std::int64_t faces = s.faces.size(0);
  const float lowest = -std::numeric_limits<float>::infinity();
  at::Tensor top_offset = at::full({faces}, lowest), top_height = at::full({faces}, lowest);
  std::vector<LayerOrderCheck> out;
  for (const auto& layer : avatar.layers) {
    const auto& g = layer.gaussians;
    LayerOrderCheck c;
    c.layer = layer.name;
    c.gaussians = g.size();
    const at::Tensor offset = model::offsets(g, s), height = face_heights(g, s);
    const at::Tensor offset_below = top_offset.index_select(0, g.face_id);
    c.over_lower = at::isfinite(offset_below).sum().item<std::int64_t>();
    c.offset_violation_percent =
        percent((offset < offset_below).sum().item<std::int64_t>(), c.gaussians);
    c.height_violation_percent = percent(
        (height < top_height.index_select(0, g.face_id)).sum().item<std::int64_t>(), c.gaussians);
    model::raise_face_maximum(top_offset, g.face_id, offset);
    model::raise_face_maximum(top_height, g.face_id, height);
    out.push_back(c);
  }
  return out;
}

double PoseCheck::worst_layer_offset_violation() const {
  double worst = 0;
  for (const auto& l : layers) worst = std::max(worst, l.offset_violation_percent);
  return worst;
}

double PoseCheck::worst_layer_height_violation() const {
  double worst = 0;
  for (const auto& l : layers) worst = std::max(worst, l.height_violation_percent);
  return worst;
}

PoseCheck check_pose(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                     const model::PosedRig& posed) {
  at::NoGradGuard no_grad;
  PoseCheck c;
  if (avatar.num_gaussians() > 0) {
    const at::Tensor means = avatar::avatar_splats(avatar, posed.surface).geometry.means;
    c.body_paper = penetration_paper(means, posed.coarse_vertices, rig.coarse.faces());
    c.body_exact = penetration_exact(means, posed.coarse_vertices, rig.coarse.faces());
  }
  c.layers = check_layer_order(avatar, posed.surface);
  return c;
}

Json to_json(const PenetrationResult& p) {
  return {{"rate_percent", p.rate_percent},
          {"depth_mm", p.depth_mm},
          {"points", p.points},
          {"penetrating", p.penetrating}};
}

Json to_json(const PoseCheck& c) {
  Json layers = Json::array();
  for (const auto& l : c.layers) {
    layers.push_back({{"layer", l.layer},
                      {"gaussians", l.gaussians},
                      {"over_lower_layers", l.over_lower},
                      {"offset_order_violation_percent", l.offset_violation_percent},
                      {"height_order_violation_percent", l.height_violation_percent}});
  }
  return {{"body_penetration_paper", to_json(c.body_paper)},
          {"body_penetration_exact", to_json(c.body_exact)},
          {"layers", layers}};
}

std::string summary(const PoseCheck& c) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "body penetration %.2f %% (paper metric), %.2f %% (exact); layers below a lower "
                "layer: %.2f %% (offsets along the normal ray), %.2f %% (heights above the face)",
                c.body_paper.rate_percent, c.body_exact.rate_percent,
                c.worst_layer_offset_violation(), c.worst_layer_height_violation());
  return buf;
}

}  // namespace dama::eval

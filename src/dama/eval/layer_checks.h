#pragma once
// Physical plausibility of a layered avatar in one pose: body penetration of every Gaussian
// (the paper's metric and the exact signed distance) and, per layer, how much of it lies
// below the layers under it. Used after reconstruction, every animation frame and every
// transfer / reorder.
#include <string>
#include <vector>

#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"
#include "dama/eval/metrics.h"

namespace dama::eval {

struct LayerOrderCheck {
  std::string layer;
  std::int64_t gaussians = 0;
  // Over the faces that a lower layer also covers: Gaussians whose total offset δ is below the
  // largest offset of the lower layers on that face (the construction's own order, along the
  // interpolated normal ray), and those whose height above the face plane is below the highest
  // lower Gaussian's there. Both as % of the layer's Gaussians.
  std::int64_t over_lower = 0;
  double offset_violation_percent = 0;
  double height_violation_percent = 0;
};

// surface: the pose the avatar is checked in. One entry per layer, in stacking order.
std::vector<LayerOrderCheck> check_layer_order(const avatar::LayeredAvatar& avatar,
                                               const model::AnchorSurface& surface);

struct PoseCheck {
  PenetrationResult body_paper, body_exact;  // all Gaussians against the posed coarse body
  std::vector<LayerOrderCheck> layers;
  double worst_layer_offset_violation() const;  // %
  double worst_layer_height_violation() const;  // %
};

PoseCheck check_pose(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                     const model::PosedRig& posed);

Json to_json(const PenetrationResult& p);
Json to_json(const PoseCheck& check);
// A few lines for the terminal: body penetration and the worst layer.
std::string summary(const PoseCheck& check);

}  // namespace dama::eval

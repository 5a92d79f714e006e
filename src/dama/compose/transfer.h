#pragma once
// The composition operations end to end: restack an edited avatar, refine the layers that moved,
// and check the result (body penetration and layer order), as `dama transfer` and `dama layers`
// run them.
#include <filesystem>
#include <string>
#include <vector>

#include "dama/compose/layers.h"
#include "dama/compose/refine.h"
#include "dama/eval/layer_checks.h"

namespace dama::compose {

struct ComposeReport {
  std::vector<std::pair<std::string, RefineReport>> refined;  // by layer name
  eval::PoseCheck check;                                      // in the avatar's own pose
};

// Restacks `avatar` in its own pose; then each named layer is refined towards the way it looked
// before the restack (RefineOptions), and the avatar is restacked again so the layers above the
// refined ones sit on their new offsets, and Gaussians that the raised offsets carry into another
// body part are lowered (avatar::keep_clear_of_the_body). refine: layer names (may be empty); gap:
// metres between stacked layers (avatar::restack).
ComposeReport restack_and_refine(avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                                 const std::vector<std::string>& refine,
                                 const RefineOptions& options, double gap);

constexpr double kDefaultStackGap = 0.002;  // metres: about a garment's thickness

struct TransferOptions {
  std::string layer;                 // the source layer's name
  std::string name;                  // its name in the target (empty: the source's, made unique)
  std::vector<std::string> replace;  // target layers removed first
  std::vector<std::string> order;    // reorder_layers() after inserting (may name the new layer)
  double gap = kDefaultStackGap;
  bool refine = true;
  RefineOptions refine_options;
  // When set: naive_*.png (copied, not stacked), stacked_*.png and refined_*.png, front and
  // back views framed on the moved layer, rendered on refine_options.device.
  std::filesystem::path previews;
};

struct TransferResult {
  std::string name;  // the new layer's name in the target
  ComposeReport report;
};

// Copies layer `options.layer` of `source` onto `target` (same body topology, any shape and pose):
// its Gaussians are recomputed on the target body from their faces and anchored parameters,
// inserted (default: above the layers of its rank), stacked over the layers below and refined.
TransferResult transfer_layer(const avatar::LayeredAvatar& source, avatar::LayeredAvatar& target,
                              const model::BodyRig& rig, const TransferOptions& options);

Json to_json(const ComposeReport& report);
// One line per layer for the terminal.
std::string layer_table(const ComposeReport& report);

}  // namespace dama::compose

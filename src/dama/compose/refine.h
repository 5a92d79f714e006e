#pragma once
// Refining a moved layer (DAMA §3.6): after a transfer or a restack shifts a garment outwards,
// its barycentrics and offsets are optimised so that it looks like its reference again: L_c
// against the reference layer's standalone rendering, and L_m between the garment's mask in the
// composite (this layer white, every other layer black) and the reference's mask with the layers
// above it drawn black. Colours, scales and rotations stay fixed, and every offset stays above
// the layers below (the restacked base is not optimised).
#include <cstdint>
#include <string>

#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"

namespace dama::compose {

struct RefineOptions {
  int iterations = 200;
  int views = 12;               // framing cameras around the body at three elevations
  int resolution = 256;         // square renders
  double lr_position = 0.0016;  // × the camera distance, like stage 3's rate × the rig radius
  double mask_weight = 10;      // the paper's stage-3 mask weight
  std::uint64_t seed = 0;
  // Where the loop runs: cpu, cuda, cuda:N or auto (render::select_device).
  std::string device = "auto";
};

struct RefineReport {
  int iterations = 0;
  double loss_before = 0, loss_after = 0;  // L_c + w·L_m over every view, on grey
  double mean_bary_shift_mm = 0;           // how far the in-face positions moved
  double seconds = 0;
};

// avatar.layers[layer] is optimised in place; reference: its Gaussians as they should look on
// `surface` (e.g. the copied layer before restacking), with the same face ids and count.
RefineReport refine_layer(avatar::LayeredAvatar& avatar, int layer,
                          const model::AnchoredGaussians& reference,
                          const model::AnchorSurface& surface, const RefineOptions& options);

Json to_json(const RefineReport& report);

}  // namespace dama::compose

#pragma once
// dama reconstruct: dataset directory → layered avatar directory, stages 1–3 with checkpoints.
#include <filesystem>
#include <limits>
#include <map>
#include <string>

#include "dama/recon/config.h"

namespace dama::recon {

struct ReconstructOptions {
  std::filesystem::path data;
  std::filesystem::path out;
  ReconConfig config;
  std::string body_model_path;  // overrides scene.json's body.model_path when set
  bool resume = false;          // continue a killed run in `out` (checkpoints/)
  // Where the optimisation loops run: cpu, cuda, cuda:N or auto (render::select_device).
  std::string device = "auto";
};

struct ReconstructSummary {
  std::map<std::string, double>
      stage_seconds;                          // stage1, stage2, stage3 (or baseline_2dgs), outputs
  double stage1_train_view_miou = 0;          // lifted labels rendered vs the training masks
  double stage1_train_view_miou_on_body = 0;  // the same where both are foreground
  std::int64_t stage2_relabelled_faces = 0;
  std::int64_t gaussians = 0;
  // The body fit's containment distance (px at 256², body_refinement.h), given and refined;
  // NaN when the body was not refined.
  double body_outside_given_px = std::numeric_limits<double>::quiet_NaN();
  double body_outside_refined_px = std::numeric_limits<double>::quiet_NaN();
  // The body fit's objective, given and refined (NaN when not refined), and whether the given
  // fit was kept (the refinement did not lower its objective, or crossed itself more).
  double body_objective_given = std::numeric_limits<double>::quiet_NaN();
  double body_objective_refined = std::numeric_limits<double>::quiet_NaN();
  bool body_fit_kept_given = false;
};

// Writes into options.out: avatar.json, layers/, body.npz (body_given.npz beside it when the
// fit was refined), config.json, export/{posed,canonical}/,
// labels/ (anchor-face labels after stages 1 and 2), renders/ (test views per layer and
// composite), summary.json, checkpoints/. Never reads the data's gt/.
ReconstructSummary reconstruct(const ReconstructOptions& options);

}  // namespace dama::recon

#include "dama/recon/config.h"

#include <algorithm>
#include <cmath>

#include "dama/avatar/layered_avatar.h"

namespace dama::recon {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(
    Stage1Config, iterations, label_smoothness_from, lambda_color, lambda_scale, lambda_normal,
    lambda_label, neighbours, lr_position, lr_logits, lr_scale, lr_rotation, refine_body,
    body_iterations, body_lambda_silhouette, body_lambda_skin, body_lambda_pose,
    body_pose_sigma_deg, body_lambda_translation, body_translation_sigma, body_lambda_shape,
    body_lr_pose, body_lr_translation, body_lr_shape, body_lambda_garment, body_garment_sigma_px,
    body_lambda_contour, body_skin_pixels, body_views_per_iteration)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Stage2Config, enabled, area_threshold)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(
    Stage3Config, iterations_per_layer, joint_iterations, copies_garment, copies_skin, lambda_color,
    lambda_mask, lambda_aniso, lambda_thin, thin_scale, thin_scale_min_pixels, thin_scale_cap,
    lambda_normal, lambda_distance, lambda_rotation, lr_position, lr_color, lr_scale, lr_rotation,
    lr_opacity, decay_position, init_offsets_from_hull, skin_from_hull, hull_fraction,
    hull_max_height, init_color_from_images, skin_under_garments, distance_on_surface, hair_priors,
    joint_rotations, joint_colors, joint_scales, optimise_opacity, initial_opacity, joint_body,
    joint_body_lr_pose, joint_body_lr_translation, joint_body_lambda_pose,
    joint_body_lambda_translation)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ReconConfig, preset, seed, resolution, subdivide,
                                                builtin_faces, mean_param, method, checkpoint_every,
                                                stage1, stage2, stage3)

namespace {

// Every key of `given` must exist in `known` (recursively for objects).
void check_known_keys(const Json& given, const Json& known, const std::string& source,
                      const std::string& path) {
  if (!given.is_object()) return;
  for (const auto& [key, value] : given.items()) {
    const std::string where = path.empty() ? key : path + "." + key;
    if (!known.contains(key)) throw Error(source, "unknown configuration key '" + where + "'");
    if (value.is_object()) check_known_keys(value, known.at(key), source, where);
  }
}

}  // namespace

namespace {

// Fewer iterations than the paper's: the label logits keep the paper's total travel
// (lr × iterations), or a short run could never move a face off its initial skin label.
void scale_logit_rate(Stage1Config& s) {
  const Stage1Config paper;
  s.lr_logits = paper.lr_logits * paper.iterations / s.iterations;
}

// Likewise for the colours of stage 3 (they start grey), up to 0.02: above it Adam's nearly
// constant step size turns the colours of rarely seen Gaussians into noise.
void scale_color_rate(Stage3Config& s) {
  const Stage3Config paper;
  s.lr_color = std::min(0.02, paper.lr_color * paper.iterations_per_layer / s.iterations_per_layer);
}

}  // namespace

ReconConfig preset_config(const std::string& name) {
  ReconConfig c;
  c.preset = name;
  if (name == "paper") return c;
  if (name == "fast") {
    c.resolution = 256;
    c.subdivide = 0;
    c.checkpoint_every = 200;
    c.stage1.iterations = 600;
    scale_logit_rate(c.stage1);
    // The colour rate of 300-step layers (the paper's travel over 300 steps), measured with
    // shorter layer steps and a longer joint step, where the colours go on at a decaying rate.
    c.stage3.iterations_per_layer = 300;
    scale_color_rate(c.stage3);
    c.stage3.iterations_per_layer = 200;
    c.stage3.joint_iterations = 600;
    c.stage3.copies_garment = 3;
    // Garment surfels of ~0.75 px (8 mm pixels at 256² and a 2.2 m rig): anti-aliased, thinner
    // ones are drawn translucent (docs/reconstruction.md).
    c.stage3.thin_scale = 0.006;
    c.stage3.thin_scale_min_pixels = 0;  // the value above is already 0.75 px at 256²
    // The mask term at 0.1 instead of the authors' 10: the colour term on a random background
    // sees the outline too, and a strong mask term held the garments inside their surface
    // (measured on the synthetic subjects, docs/reconstruction.md).
    c.stage3.lambda_mask = 0.1;
    return c;
  }
  if (name == "test") {
    c.resolution = 96;
    c.subdivide = 0;
    c.checkpoint_every = 50;
    c.stage1.iterations = 120;
    c.stage1.body_iterations = 100;
    scale_logit_rate(c.stage1);
    c.stage3.iterations_per_layer = 40;
    c.stage3.joint_iterations = 30;
    c.stage3.copies_garment = 2;
    c.stage3.thin_scale = 0.016;  // ~0.75 px at 96²
    c.stage3.thin_scale_min_pixels = 0;
    scale_color_rate(c.stage3);
    return c;
  }
  throw Error("--preset", "unknown preset '" + name + "' (paper, fast, test)");
}

namespace {

void require_non_negative_numbers(const Json& j, const std::string& source,
                                  const std::string& path) {
  for (const auto& [key, value] : j.items()) {
    const std::string where = path.empty() ? key : path + "." + key;
    if (value.is_object()) require_non_negative_numbers(value, source, where);
    if (!value.is_number()) continue;
    const double v = value.get<double>();
    require(std::isfinite(v) && v >= 0, source,
            "'" + where + "' must be a finite number ≥ 0, not " + value.dump());
  }
}

}  // namespace

void validate_config(const ReconConfig& c, const std::string& source) {
  require_non_negative_numbers(config_to_json(c), source, "");
  const auto check = [&](bool ok, const std::string& key, const std::string& rule) {
    require(ok, source, "'" + key + "' " + rule);
  };
  check(c.resolution == 0 || (c.resolution >= 16 && c.resolution <= 8192), "resolution",
        "must be 0 (the data's) or in 16..8192");
  check(c.subdivide <= avatar::kMaxSubdivide, "subdivide",
        "must be in 0.." + std::to_string(avatar::kMaxSubdivide));
  check(c.builtin_faces >= 1000 && c.builtin_faces <= 1000000, "builtin_faces",
        "must be in 1000..1000000");
  check(c.mean_param == "positive" || c.mean_param == "signed" || c.mean_param == "free",
        "mean_param", "must be positive, signed or free, not '" + c.mean_param + "'");
  check(c.method == "dama" || c.method == "2dgs", "method",
        "must be dama or 2dgs, not '" + c.method + "'");
  check(c.checkpoint_every >= 1, "checkpoint_every", "must be ≥ 1");
  check(c.stage1.iterations >= 1, "stage1.iterations", "must be ≥ 1");
  check(c.stage1.neighbours >= 1, "stage1.neighbours", "must be ≥ 1");
  check(c.stage1.label_smoothness_from <= 1, "stage1.label_smoothness_from", "must be in 0..1");
  check(c.stage1.body_views_per_iteration >= 1, "stage1.body_views_per_iteration", "must be ≥ 1");
  check(c.stage1.body_skin_pixels >= 1, "stage1.body_skin_pixels", "must be ≥ 1");
  check(c.stage1.body_pose_sigma_deg > 0 && c.stage1.body_translation_sigma > 0,
        "stage1.body_pose_sigma_deg/body_translation_sigma", "must be > 0");
  check(c.stage1.body_garment_sigma_px > 0, "stage1.body_garment_sigma_px", "must be > 0");
  check(c.stage3.copies_garment >= 1, "stage3.copies_garment", "must be ≥ 1");
  check(c.stage3.copies_skin >= 1, "stage3.copies_skin", "must be ≥ 1");
  check(c.stage3.thin_scale > 0, "stage3.thin_scale", "must be > 0");
  check(c.stage3.hull_fraction <= 1, "stage3.hull_fraction", "must be in 0..1");
  check(c.stage3.initial_opacity > 0 && c.stage3.initial_opacity < 1, "stage3.initial_opacity",
        "must be in (0, 1)");
}

ReconConfig config_from_json(const Json& j, ReconConfig base, const std::string& source) {
  require(j.is_object(), source, "configuration must be a JSON object");
  const Json known = base;
  check_known_keys(j, known, source, "");
  Json merged = known;
  merged.merge_patch(j);
  ReconConfig config;
  try {
    config = merged.get<ReconConfig>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(source, std::string("invalid configuration value: ") + e.what());
  }
  validate_config(config, source);
  return config;
}

Json config_to_json(const ReconConfig& config) {
  return config;
}

}  // namespace dama::recon

#pragma once
// Every hyper-parameter of the reconstruction, in one JSON-serialisable struct. Defaults are the
// paper's (supplementary §A and the authors' code, REFERENCE.md §C, §G); presets scale the work.
#include <cstdint>
#include <string>

#include "dama/core/json.h"

namespace dama::recon {

struct Stage1Config {  // label lifting
  int iterations = 10000;
  double label_smoothness_from = 0.5;  // L_ℓ switched on at this fraction of the iterations
  double lambda_color = 1.0;           // L_c: rendered label probabilities vs one-hot masks (L1)
  double lambda_scale = 10.0;          // L_s: scales stay near the body Gaussians'
  double lambda_normal = 0.1;          // L_n: depth–normal consistency
  double lambda_label = 0.1;           // L_ℓ: KL between neighbouring label distributions
  int neighbours = 5;                  // nearest face centres for L_ℓ, computed once
  double lr_position = 0.0016;         // × the camera rig radius, decayed to 1e-3 of it
  double lr_logits = 0.0025;
  double lr_scale = 0.005;
  double lr_rotation = 0.001;
  // Refinement of the given body fit before lifting (body_refinement.h). Distances are in pixels
  // of a 256-pixel image side, whatever the training resolution.
  bool refine_body = true;
  int body_iterations = 800;
  double body_lambda_silhouette = 1.0;  // mean distance of the vertices outside the silhouettes
  double body_lambda_skin = 1.0;        // mean distance of skin pixels beyond the body's projection
  double body_lambda_pose = 0.005;  // Σ_j ρ(‖Δθ_j‖), ρ(x) = x² / (x² + σ²): Geman–McClure
  double body_pose_sigma_deg = 8.0;
  double body_lambda_translation = 0.002;  // ‖Δt‖² / σ_t²
  double body_translation_sigma = 0.05;    // m
  double body_lambda_shape = 0.005;        // ‖Δβ‖²
  double body_lr_pose = 0.005;             // rad
  double body_lr_translation = 0.003;      // m
  double body_lr_shape = 0.01;
  // ρ(distance of garment pixels beyond the body's projection), ρ(x) = σ x² / (x² + σ²): a limb
  // is pulled towards the middle of its sleeve or trouser leg, a loose hem hardly pulls.
  double body_lambda_garment = 0.5;
  double body_garment_sigma_px = 2.0;
  // ρ(distance of the body's rim to the outline where it is skin against background), sub-pixel
  // from the images' alpha.
  double body_lambda_contour = 0.3;
  int body_skin_pixels = 2000;       // skin (and garment) pixels per view (an even subsample)
  int body_views_per_iteration = 4;  // interleaved subsets of the training views
};

struct Stage2Config {  // topology-aware label refinement
  bool enabled = true;
  // Components with area below area_threshold · extent² are relabelled, extent being the largest
  // side of the body's bounding box (the authors' τ = 0.001 for a unit-size subject).
  double area_threshold = 0.001;
};

struct Stage3Config {  // per-layer geometry + appearance, then joint refinement of positions
  int iterations_per_layer = 2000;
  int joint_iterations = 2000;
  int copies_garment = 8;  // Gaussians per face for shoes, upper, lower, outer
  int copies_skin = 1;     // for skin and hair
  double lambda_color = 1.0;
  double lambda_mask = 10.0;
  double lambda_aniso = 10.0;  // skin/hair: relu(max s / min s − 1)
  double lambda_thin = 1e4;    // garments: |s − thin_scale| (authors' choice)
  double thin_scale = 0.002;
  // … but at least this many pixels at the body (training views): anti-aliased, a sub-pixel
  // surfel is drawn translucent. On the synthetic rig 0.75 px is 1.5 mm at 1024², 3 mm at 512².
  double thin_scale_min_pixels = 0.75;
  bool thin_scale_cap = true;  // garment scales above thin_scale penalised only (authors: both)
  double lambda_normal = 0.1;
  double lambda_distance = 1.0;    // L_d: canonical distance of μ to its face centre
  double lambda_rotation = 100.0;  // L_r: 1 − ⟨q, q_face⟩ in the canonical pose
  double lr_position = 0.0016;
  double lr_color = 0.0025;
  double lr_scale = 0.005;
  double lr_rotation = 0.001;
  double lr_opacity = 0.05;
  // The recipe (each a switch for the ablation; REFERENCE.md §G for the authors' choices).
  bool decay_position = false;  // decay the position rates to 1e-3 within each step (authors: no)
  bool init_offsets_from_hull = true;  // garments and hair start at the training masks' visual hull
  bool skin_from_hull = false;         // … and the skin too (a fitted body under a real skin)
  double hull_fraction = 1.0;          // … at this fraction of the hull height
  double hull_max_height = 0.08;       // m, longest normal ray examined
  bool init_color_from_images = true;  // colours start at the label's mean training colour
  bool skin_under_garments = true;     // a skin Gaussian on every face, drawn under the garments
  bool distance_on_surface = true;     // L_d on the anchor point Σ b v (not the lifted mean)
  bool hair_priors = false;            // L_d and L_r for hair too (authors: no)
  bool joint_rotations = true;         // the joint step also optimises rotations (authors: yes)
  bool joint_colors = true;            // … and every fitted layer's colours (authors: no)
  bool joint_scales = true;            // … and every fitted layer's scales and opacities
  bool optimise_opacity = true;    // per-layer opacities (authors: fixed 0.999); soft silhouettes
  double initial_opacity = 0.999;  // of every fitted layer's Gaussians
  // The joint step also corrects the body's pose and placement (the 22 rotations and the
  // translation; the shape stays) through the composite's colour and mask terms, under
  // stage 1's robust prior towards the body it starts from, with these weights.
  bool joint_body = false;
  double joint_body_lr_pose = 1e-3;             // rad, decayed to 1e-3 of it
  double joint_body_lr_translation = 4e-4;      // m, likewise
  double joint_body_lambda_pose = 0.02;         // Σ_j ρ(‖Δθ_j‖), Geman–McClure, σ 8°
  double joint_body_lambda_translation = 0.02;  // ‖Δt‖² / (5 cm)²
};

struct ReconConfig {
  std::string preset = "paper";
  std::uint64_t seed = 0;
  int resolution = 0;                   // longest image side used for training; 0 = the data's own
  int subdivide = 1;                    // midpoint subdivisions of the body before anchoring
  std::int64_t builtin_faces = 30000;   // the built-in body template's faces (SMPL-X: unused)
  std::string mean_param = "positive";  // positive | signed | free (Table 3 ablation)
  // "dama", or "2dgs": the plain 2DGS baseline instead of stages 1–3 (free surfels, no layers),
  // trained for 4 × stage3.iterations_per_layer + stage3.joint_iterations steps.
  std::string method = "dama";
  int checkpoint_every = 500;  // iterations between checkpoints
  Stage1Config stage1;
  Stage2Config stage2;
  Stage3Config stage3;
};

// "paper": the paper's counts at the data's resolution; "fast": CPU-friendly, 256²;
// "test": seconds, for CI. Unknown names are a dama::Error naming --preset.
ReconConfig preset_config(const std::string& name);

// Overrides fields of `base` from a JSON object; unknown keys are errors naming `source`.
ReconConfig config_from_json(const Json& j, ReconConfig base, const std::string& source);
Json config_to_json(const ReconConfig& config);

// Throws dama::Error naming `source` and the key for a value no run can use: a negative or
// non-finite number (no key may be negative), no Gaussian per face, a resolution outside
// 16..8192 (0: the data's), a subdivision beyond kMaxSubdivide, an unknown mean parameterisation
// or method, fractions and opacities outside their ranges.
void validate_config(const ReconConfig& config, const std::string& source);

}  // namespace dama::recon

#pragma once
// Correcting the given body fit from the training masks, before the labels are lifted onto it.
// Every Gaussian is anchored to the body, and positive offsets cannot move a surfel inward or
// sideways, so a limb posed a few degrees off puts its garment where the images do not see it.
//
// What the masks say about the body regardless of the garments over it:
//   - containment: every body vertex projects inside the foreground silhouette of every view
//     (the body is inside every layer's visual hull);
//   - skin coverage: every pixel labelled skin is covered by the projected body (skin is the
//     body's own surface).
// Neither needs visibility, and neither pulls the body out into a loose garment, which a label or
// alpha render against the masks would. Both are one-sided and hold a limb to about a pixel; where
// the outline is bare skin against background, a robust contour term puts the body's rim on it,
// both ways and to a fraction of a pixel (from the images' alpha mattes, on a finer grid), which
// is what fixes the shape. A further robust term pulls pose and placement (not shape)
// so that the pixels of shirts and trousers lie over the projected body: a limb moves towards the
// middle of its sleeve or trouser leg, which the first two leave anywhere inside it. The global
// orientation, translation, the 21 body joints and the betas move under these terms and a prior
// towards the given fit: a robust (Geman–McClure) penalty per joint, so that one badly wrong joint
// can still move while an unobserved one stays where it was, and quadratic penalties on translation
// and shape. The body models carry no joint limits; a refined body that self-intersects more than
// the given one is pulled back towards it. A refinement that ends with a higher objective than the
// given fit's is not kept.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "dama/body/body_model.h"
#include "dama/body/skeleton.h"
#include "dama/recon/config.h"
#include "dama/recon/optimisation.h"
#include "dama/recon/training_data.h"

namespace dama::recon {

struct BodyRefinement {
  body::BodyParams params;         // the refined body
  double loss_given = 0;           // the objective at the given fit
  double loss_refined = 0;         // … and at the refined one
  double silhouette_given_px = 0;  // mean containment distance of the vertices (px at 256²)
  double silhouette_refined_px = 0;
  std::int64_t self_intersections_given = 0, self_intersections_refined = 0;
  int pullbacks = 0;  // halvings towards the given fit forced by self-intersection growth
  // The given fit was kept: the refinement crossed itself more than it, or did not lower the
  // objective on all the views.
  bool kept_given = false;
};

// Refines `given` on the views that have masks (CPU tensors). `checkpoints` (optional) makes the
// run resumable under the stage name "body". The optimisation runs on `device` (the views and
// the body model copied there; the nearest-point searches on the CPU); the result is on the CPU.
BodyRefinement refine_body(const std::vector<View>& views, const body::BodyModel& model,
                           const body::BodyParams& given, const Stage1Config& config,
                           const Checkpointer* checkpoints = nullptr, int checkpoint_every = 0,
                           at::Device device = at::kCPU);

// The refined quantities, as offsets from a body fit.
struct BodyDeltas {
  at::Tensor rotations;    // (22,3) axis-angle added to the global orientation and body joints
  at::Tensor translation;  // (3)
  at::Tensor betas;        // (B) added to the first B betas (B may be 0, or undefined)
};
constexpr int kRefinedJoints = 1 + body::kNumBodyJoints;  // the global orientation + 21 joints

// Vertices (V,3) of `base` moved by `d`, differentiable in d.
at::Tensor offset_body_vertices(const body::BodyModel& model, const body::BodyParams& base,
                                const BodyDeltas& d);
// `base` moved by `d` (detached).
body::BodyParams apply(const body::BodyParams& base, const BodyDeltas& d);

// λ_θ Σ_j ρ(‖Δθ_j‖) with Geman–McClure ρ(x) = x² / (x² + σ²) (one badly wrong joint can still
// move), + λ_t ‖Δt‖² / σ_t² + λ_β ‖Δβ‖². A scalar tensor, differentiable in d.
struct BodyPrior {
  double lambda_pose, pose_sigma_deg, lambda_translation, translation_sigma, lambda_shape;
};
at::Tensor body_prior(const BodyDeltas& d, const BodyPrior& weights);

// A field of distances (H,W) float32 (H, W ≥ 2) sampled bilinearly between its cell centres,
// differentiable in the sample points. A point (x, y) of index coordinates lies at
// (x, y) · scale + shift in cell coordinates (cell centres at integers); beyond the border the
// value at the nearest border point plus the distance to it (L1, cells). One grid_sampler call.
class DistanceField {
 public:
  DistanceField() = default;
  DistanceField(const at::Tensor& values, double scale = 1, double shift = 0);

  bool defined() const { return grid_.defined(); }
  DistanceField to(at::Device device) const;
  // xy: (N,2) float32 → (N) float32, in cells.
  at::Tensor sample(const at::Tensor& xy) const;

 private:
  at::Tensor grid_;                    // (1,1,H,W)
  at::Tensor to_normalised_, offset_;  // (2): grid_sampler's coordinates = xy · a + b
  at::Tensor half_extent_;  // (2): cells per normalised unit, (W − 1)/2 and (H − 1)/2
};

// Euclidean distance (pixels) from every pixel centre to the nearest foreground pixel centre,
// 0 on the foreground; +inf everywhere when there is none. foreground: (H,W) bool → (H,W) float32.
at::Tensor distance_to_foreground(const at::Tensor& foreground);

// Signed distance to the outline where `coverage` (H,W) float32 crosses 0.5, on a grid `scale`
// times finer (bilinear upsampling of the coverage): (H·scale, W·scale) float32 in fine cells,
// > 0 outside, the outline half a cell from the cell centres on either side of it.
at::Tensor signed_distance_to_outline(const at::Tensor& coverage, int scale);

}  // namespace dama::recon

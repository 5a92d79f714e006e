#pragma once
// Fitting a body model (the built-in body or SMPL-X) to a part-labelled subject mesh, from no
// knowledge of the body: global orientation, translation, the 21 body joints and the shape.
//
// Start: the subject's height (the built-in body's stature coefficient), its principal
// horizontal axis (left–right, for the turn about the vertical) and four candidate starts —
// T- or A-pose arms, facing either way along that axis —, each optimised briefly; the best is
// optimised to the end. The objective, on correspondences recomputed every iteration (ICP):
//   - skin, both ways: body vertices whose nearest subject point is skin lie on it; skin
//     samples of the subject lie on the body (point-to-plane plus a little point-to-point);
//   - clothing, one-sided: a body vertex whose nearest subject point is a garment (or hair) must
//     be behind it (inside the clothed surface), and is weakly drawn towards it;
//   - priors: the joints near their start, the shape near zero.
// Correspondences further than 15 cm are ignored as outliers. Neither body model carries joint
// limits; the pose prior keeps joints that nothing observes where they started.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>

#include "dama/body/body_model.h"
#include "dama/body/body_params.h"

namespace dama::importer {

struct BodyFitOptions {
  int iterations = 300;       // of the chosen start
  int start_iterations = 60;  // of each candidate start
  int64_t skin_samples = 4000;
  double learning_rate = 0.01;
  std::uint64_t seed = 0;
};

struct BodyFitReport {
  body::BodyParams params;
  std::string start;        // the chosen start, e.g. "A-pose arms, yaw 3.1°"
  double skin_mean_mm = 0;  // subject skin → fitted body surface
  double skin_p95_mm = 0;
  double outside_percent = 0;       // body vertices under clothing lying outside it by > 2 mm
  double outside_skin_percent = 0;  // body vertices under skin lying outside it by > 2 mm
  double loss = 0;
  int iterations = 0;
  double seconds = 0;
  std::string verdict;  // "good" or why the fit is poor
  bool poor = false;
};

// The subject: vertices (V,3) float32 metres, y up, on the floor; faces (F,3) int64 with labels
// (F) int64 (core/labels.h ids). `start` (optional): begin from these parameters instead (a
// given fit), with the prior drawing towards them. Progress is shown as "body fit".
BodyFitReport fit_body(const body::BodyModel& model, const at::Tensor& vertices,
                       const at::Tensor& faces, const at::Tensor& face_labels,
                       const BodyFitOptions& options, const body::BodyParams* start = nullptr);

}  // namespace dama::importer

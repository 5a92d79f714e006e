#pragma once
// The subject's body: built-in body parameters from a SubjectSpec (shape and A-pose), the posed
// surface the garments are cut from, and the "fitted" parameters handed to reconstruction
// (ground truth plus fitting noise).
#include <cstdint>

#include "dama/body/body_model.h"
#include "dama/body/body_params.h"
#include "dama/synth/body_frame.h"
#include "dama/synth/subject.h"

namespace dama::synth {

// True parameters: builtin betas from the subject's shape, body_pose = A-pose with the subject's
// variations, global_orient = its yaw, transl = 0.
body::BodyParams subject_body_params(const SubjectSpec& subject);

// Rest and posed surface, weights and rest joints of `model` under `params`.
BodySurface body_surface(const body::BodyModel& model, const body::BodyParams& params);

struct FitNoise {
  double rotation_deg = 3.0;   // per joint (global orient and the 21 body joints): random axis,
                               // angle ~ |N(0, rotation_deg)|
  double shape = 0.015;        // relative error of stature, girth, shoulder and hip width
  double translation = 0.005;  // m, per axis (normal)
};

// Ground truth + noise, deterministic from `seed`. Zero noise returns the truth.
body::BodyParams fitted_body_params(const body::BodyParams& truth, const body::BodyModel& model,
                                    const FitNoise& noise, std::uint64_t seed);

}  // namespace dama::synth

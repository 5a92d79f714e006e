#pragma once
// How far a body fit is from the true body (synthetic data: gt/body.npz).
#include "dama/body/body_model.h"

namespace dama::eval {

struct BodyError {
  double joint_mm = 0;   // mean distance of the posed pelvis and 21 body joints
  double vertex_mm = 0;  // mean distance of the posed vertices
};

BodyError body_error(const body::BodyModel& model, const body::BodyParams& fit,
                     const body::BodyParams& truth);

}  // namespace dama::eval

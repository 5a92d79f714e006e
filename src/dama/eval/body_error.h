#pragma once
// How far a body fit is from the true body (synthetic data: gt/body.npz).
#include <string>

#include "dama/body/body_model.h"

namespace dama::eval {

struct BodyError {
  double joint_mm = 0;      // mean distance of the posed pelvis and 21 body joints
  double vertex_mm = 0;     // mean distance of the posed vertices
  std::string worst_joint;  // the joint farthest from its true place, and that distance
  double worst_joint_mm = 0;
};

BodyError body_error(const body::BodyModel& model, const body::BodyParams& fit,
                     const body::BodyParams& truth);

}  // namespace dama::eval

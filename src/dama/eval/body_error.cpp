#include "dama/eval/body_error.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include "dama/body/skeleton.h"

namespace dama::eval {

BodyError body_error(const body::BodyModel& model, const body::BodyParams& fit,
                     const body::BodyParams& truth) {
  at::NoGradGuard no_grad;
  const body::PosedBody a = model.pose(fit), b = model.pose(truth);
  const std::int64_t joints = 1 + body::kNumBodyJoints;
  const auto joint_mm =
      1000.0 * (a.joints.slice(0, 0, joints) - b.joints.slice(0, 0, joints)).norm(2, 1);  // (J)
  const std::int64_t worst = joint_mm.argmax().item<std::int64_t>();
  return {joint_mm.mean().item<double>(),
          1000.0 * (a.vertices - b.vertices).norm(2, 1).mean().item<double>(),
          body::joint_names()[static_cast<std::size_t>(worst)], joint_mm[worst].item<double>()};
}

}  // namespace dama::eval

#include "dama/eval/body_error.h"

#include <ATen/ATen.h>

#include "dama/body/skeleton.h"

namespace dama::eval {

BodyError body_error(const body::BodyModel& model, const body::BodyParams& fit,
                     const body::BodyParams& truth) {
  at::NoGradGuard no_grad;
  const body::PosedBody a = model.pose(fit), b = model.pose(truth);
  const std::int64_t joints = 1 + body::kNumBodyJoints;
  auto mean_mm = [](const at::Tensor& x, const at::Tensor& y) {
    return 1000.0 * (x - y).norm(2, 1).mean().item<double>();
  };
  return {mean_mm(a.joints.slice(0, 0, joints), b.joints.slice(0, 0, joints)),
          mean_mm(a.vertices, b.vertices)};
}

}  // namespace dama::eval

#include "dama/losses/regularisers.h"

#include <ATen/ATen.h>

#include "dama/core/error.h"

namespace dama::losses {

at::Tensor anisotropy_loss(const at::Tensor& scales, double max_ratio) {
  require(scales.defined() && scales.dim() == 2 && scales.size(1) >= 1, "scales",
          "expected shape (N,K)");
  require(scales.is_floating_point(), "scales", "must be a floating-point tensor");
  if (scales.size(0) == 0) return at::zeros({}, scales.options());
  // min clamped away from 0 so that a degenerate scale gives a large finite penalty.
  const at::Tensor ratio = std::get<0>(scales.max(1)) / std::get<0>(scales.min(1)).clamp_min(1e-12);
  return (ratio.clamp_min(max_ratio) - max_ratio).mean();
}

}  // namespace dama::losses

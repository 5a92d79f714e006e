#include "dama/geometry/small_vectors.h"

#include <ATen/ATen.h>

namespace dama::geometry {

at::Tensor squared_lengths(const at::Tensor& v, bool keepdim) {
  at::Tensor sum = v.select(-1, 0) * v.select(-1, 0);
  for (int64_t d = 1; d < v.size(-1); ++d) sum = sum + v.select(-1, d) * v.select(-1, d);
  return keepdim ? sum.unsqueeze(-1) : sum;
}

at::Tensor unit_vectors(const at::Tensor& v, double eps) {
  // max(|v|, eps) as sqrt(max(|v|², eps²)): the clamp keeps sqrt's gradient finite at zero.
  return v / at::sqrt(at::clamp_min(squared_lengths(v, true), eps * eps));
}

}  // namespace dama::geometry

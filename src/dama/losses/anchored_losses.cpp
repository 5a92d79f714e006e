#include "dama/losses/anchored_losses.h"

#include <ATen/ATen.h>

#include "dama/geometry/small_vectors.h"

namespace dama::losses {

at::Tensor scale_prior(const at::Tensor& log_scale, const at::Tensor& reference) {
  return (at::exp(log_scale) - reference).abs().mean();
}

at::Tensor label_smoothness(const at::Tensor& logits, const at::Tensor& neighbours) {
  const auto log_p = at::log_softmax(logits, 1);  // (N,K)
  const auto log_q = log_p
                         .index_select(0, neighbours.reshape(-1))  // (N·k,K)
                         .view({neighbours.size(0), neighbours.size(1), logits.size(1)});
  const auto p = log_p.exp().unsqueeze(1);  // (N,1,K)
  return (p * (log_p.unsqueeze(1) - log_q)).sum(2).mean();
}

at::Tensor canonical_distance(const at::Tensor& means, const at::Tensor& centres) {
  return (means - centres).norm(2, 1).mean();
}

at::Tensor rotation_prior(const at::Tensor& rot_rel) {
  const auto w = geometry::unit_vectors(rot_rel, 1e-12).select(1, 0);
  return (1 - w).mean();
}

at::Tensor thin_scale(const at::Tensor& log_scale, double thickness) {
  return (at::exp(log_scale) - thickness).abs().mean();
}

at::Tensor thin_scale_cap(const at::Tensor& log_scale, double thickness) {
  return (at::exp(log_scale) - thickness).clamp_min(0).mean();
}

}  // namespace dama::losses

#pragma once
// Image losses and metrics in plain differentiable libtorch ops. Images are (H,W,C) or (B,H,W,C),
// floating point, values nominally in [0, data_range].
#include <ATen/core/Tensor.h>

namespace dama::losses {

// mean |a − b| over every element (DAMA's L_c and L_m). a, b: same shape.
at::Tensor l1_loss(const at::Tensor& a, const at::Tensor& b);

struct SsimOptions {
  int window = 11;          // Gaussian window size (odd)
  double sigma = 1.5;       // Gaussian window σ, px
  double data_range = 1.0;  // L: C1 = (0.01 L)², C2 = (0.03 L)²
  // true: zero-padded "same" maps averaged over every pixel (the 3D Gaussian Splatting convention,
  // used for the losses and the reported metric); false: only pixels whose window lies inside the
  // image (Wang et al. 2004), which needs H, W ≥ window.
  bool same_padding = true;
};

// Mean SSIM of a and b (per channel, averaged over channels, pixels and batch). Scalar; 1 for
// identical images.
at::Tensor ssim(const at::Tensor& a, const at::Tensor& b, const SsimOptions& options = {});

// 1 − ssim(a, b).
at::Tensor ssim_loss(const at::Tensor& a, const at::Tensor& b, const SsimOptions& options = {});

}  // namespace dama::losses

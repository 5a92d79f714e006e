#include "dama/losses/image_losses.h"

#include <ATen/ATen.h>

#include <cmath>
#include <string>
#include <vector>

#include "dama/core/error.h"

namespace dama::losses {
namespace {

void require_same_images(const at::Tensor& a, const at::Tensor& b, const std::string& what) {
  require(a.defined() && b.defined(), what, "needs two defined tensors");
  require(a.sizes() == b.sizes(), what,
          "shapes differ: " + c10::str(a.sizes()) + " vs " + c10::str(b.sizes()));
  require(a.is_floating_point() && b.is_floating_point(), what, "needs floating-point tensors");
}

// (H,W,C) or (B,H,W,C) → (B,C,H,W).
at::Tensor to_nchw(const at::Tensor& image) {
  const at::Tensor batched = image.dim() == 3 ? image.unsqueeze(0) : image;
  return batched.permute({0, 3, 1, 2}).contiguous();
}

at::Tensor gaussian_window(int size, double sigma, const at::TensorOptions& opts) {
  std::vector<double> g(size);
  double sum = 0;
  for (int i = 0; i < size; ++i) {
    const double x = i - (size - 1) / 2.0;
    g[i] = std::exp(-x * x / (2 * sigma * sigma));
    sum += g[i];
  }
  for (double& v : g) v /= sum;
  return at::tensor(g, at::kDouble).to(opts.dtype()).to(opts.device());
}

// Separable depthwise Gaussian filter of x (B,C,H,W).
at::Tensor blur(const at::Tensor& x, const at::Tensor& g, bool same) {
  const int64_t C = x.size(1), k = g.size(0);
  const int64_t pad = same ? k / 2 : 0;
  const at::Tensor gx = g.view({1, 1, 1, k}).expand({C, 1, 1, k}).contiguous();
  const at::Tensor gy = g.view({1, 1, k, 1}).expand({C, 1, k, 1}).contiguous();
  const at::Tensor none;
  const std::vector<int64_t> one = {1, 1}, pad_x = {0, pad}, pad_y = {pad, 0};
  const at::Tensor h = at::conv2d(x, gx, none, one, pad_x, one, C);
  return at::conv2d(h, gy, none, one, pad_y, one, C);
}

}  // namespace

at::Tensor l1_loss(const at::Tensor& a, const at::Tensor& b) {
  require_same_images(a, b, "l1_loss");
  return (a - b).abs().mean();
}

at::Tensor ssim(const at::Tensor& a, const at::Tensor& b, const SsimOptions& o) {
  require_same_images(a, b, "ssim");
  require(a.dim() == 3 || a.dim() == 4, "ssim", "images must be (H,W,C) or (B,H,W,C)");
  require(o.window >= 1 && o.window % 2 == 1, "ssim", "window must be odd and positive");
  require(o.sigma > 0 && o.data_range > 0, "ssim", "sigma and data_range must be positive");
  const at::Tensor x = to_nchw(a), y = to_nchw(b);
  if (!o.same_padding) {
    require(x.size(2) >= o.window && x.size(3) >= o.window, "ssim",
            "images smaller than the window need same_padding");
  }
  const at::Tensor g = gaussian_window(o.window, o.sigma, x.options());
  const double c1 = std::pow(0.01 * o.data_range, 2), c2 = std::pow(0.03 * o.data_range, 2);
  const at::Tensor mx = blur(x, g, o.same_padding), my = blur(y, g, o.same_padding);
  const at::Tensor sxx = blur(x * x, g, o.same_padding) - mx * mx;
  const at::Tensor syy = blur(y * y, g, o.same_padding) - my * my;
  const at::Tensor sxy = blur(x * y, g, o.same_padding) - mx * my;
  const at::Tensor map =
      ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2));
  return map.mean();
}

at::Tensor ssim_loss(const at::Tensor& a, const at::Tensor& b, const SsimOptions& options) {
  return 1 - ssim(a, b, options);
}

}  // namespace dama::losses

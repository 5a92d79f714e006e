#include "dama/io/montage.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/core/labels.h"

namespace dama::io {

at::Tensor colorize_labels(const at::Tensor& labels) {
  require(labels.dim() == 2 && labels.scalar_type() == at::kByte, "colorize_labels",
          "expected an (H,W) uint8 label image");
  const int max_id = labels.numel() ? labels.max().item<int>() : 0;
  require(max_id < kNumLabels, "colorize_labels",
          "label id " + std::to_string(max_id) + " is not in the label set");
  at::Tensor palette = at::empty({kNumLabels, 3}, at::kFloat);
  for (int id = 0; id < kNumLabels; ++id) {
    const auto c = label_color(id);
    for (int k = 0; k < 3; ++k) palette[id][k] = c[k] / 255.f;
  }
  return palette.index_select(0, labels.reshape({-1}).to(at::kLong))
      .reshape({labels.size(0), labels.size(1), 3});
}

namespace {

at::Tensor to_rgb(const at::Tensor& image) {
  at::Tensor im = image.dim() == 2 ? image.unsqueeze(2) : image;
  require(im.dim() == 3, "tile_images", "expected (H,W,C) images");
  const int64_t c = im.size(2);
  if (c == 1 || c == 2) return im.narrow(2, 0, 1).expand({-1, -1, 3}).to(at::kFloat);
  require(c == 3 || c == 4, "tile_images", "expected 1 to 4 channels, got " + std::to_string(c));
  return im.narrow(2, 0, 3).to(at::kFloat);
}

at::Tensor rescale(const at::Tensor& rgb, double scale) {
  if (scale == 1.0) return rgb;
  const int64_t h = std::max<int64_t>(1, std::lround(rgb.size(0) * scale));
  const int64_t w = std::max<int64_t>(1, std::lround(rgb.size(1) * scale));
  const at::Tensor chw = rgb.permute({2, 0, 1}).unsqueeze(0);
  const at::Tensor out = scale < 1.0 ? at::adaptive_avg_pool2d(chw, {h, w})
                                     : at::upsample_bilinear2d(chw, {h, w}, false);
  return out.squeeze(0).permute({1, 2, 0}).contiguous();
}

}  // namespace

at::Tensor tile_images(const std::vector<at::Tensor>& images, int cols, double scale, int gap,
                       float background) {
  require(!images.empty(), "tile_images", "no images");
  require(cols >= 1 && scale > 0 && gap >= 0, "tile_images",
          "cols ≥ 1, scale > 0 and gap ≥ 0 needed");
  std::vector<at::Tensor> cells;
  int64_t cell_h = 0, cell_w = 0;
  for (const auto& im : images) {
    cells.push_back(rescale(to_rgb(im), scale));
    cell_h = std::max(cell_h, cells.back().size(0));
    cell_w = std::max(cell_w, cells.back().size(1));
  }
  const int64_t n = static_cast<int64_t>(cells.size());
  const int64_t c = std::min<int64_t>(cols, n), rows = (n + cols - 1) / cols;
  at::Tensor out =
      at::full({rows * cell_h + (rows - 1) * gap, c * cell_w + (c - 1) * gap, 3}, background);
  for (int64_t i = 0; i < n; ++i) {
    const at::Tensor& cell = cells[static_cast<std::size_t>(i)];
    const int64_t y = (i / cols) * (cell_h + gap) + (cell_h - cell.size(0)) / 2;
    const int64_t x = (i % cols) * (cell_w + gap) + (cell_w - cell.size(1)) / 2;
    out.narrow(0, y, cell.size(0)).narrow(1, x, cell.size(1)).copy_(cell.clamp(0, 1));
  }
  return out;
}

}  // namespace dama::io

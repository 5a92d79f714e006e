#pragma once
// Figures from images: label masks in display colours and grids of images.
#include <ATen/core/Tensor.h>

#include <vector>

namespace dama::io {

// labels: (H,W) uint8 label ids → (H,W,3) float32 in the labels' display colours
// (ids outside the label set are an error).
at::Tensor colorize_labels(const at::Tensor& labels);

// images: each (H_i,W_i,C_i) float32 in [0,1], C_i ∈ {1,3,4} (grey is repeated, alpha dropped).
// Every image is scaled by `scale` (area averaging when shrinking), then placed row-major in a
// grid of `cols` columns with `gap` pixels between cells, on a `background` grey level.
// Cells take the largest scaled image's size; smaller images are centred. → (H,W,3) float32.
at::Tensor tile_images(const std::vector<at::Tensor>& images, int cols, double scale = 1.0,
                       int gap = 4, float background = 1.f);

}  // namespace dama::io

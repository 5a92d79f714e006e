#pragma once
// The views a reconstruction trains and tests on, loaded from a dataset directory and resized
// so that their longest side is at most the configured resolution (intrinsics follow).
#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

#include "dama/geometry/camera.h"
#include "dama/io/dataset.h"

namespace dama::recon {

struct View {
  geometry::Camera camera;
  at::Tensor rgb;   // (H,W,3) float32 in [0,1], composited on the dataset's background
  at::Tensor mask;  // (H,W) int64 label ids (0 = background); undefined when the view has none
};

struct TrainingData {
  std::vector<View> train;
  std::vector<View> test;
  double rig_radius = 1.5;  // mean distance of the training cameras to the world origin
};

// Area-averaged RGB and pixel-centre (nearest) labels; K scaled with the image.
View resize_view(const View& view, int longest_side);

// Loads every view of `dataset` (resolution 0: keep the data's own size).
TrainingData load_training_data(const io::Dataset& dataset, int resolution);

// Composites `rgb` over `background` (3) where mask > 0: (H,W,3).
at::Tensor on_background(const View& view, const at::Tensor& background);

}  // namespace dama::recon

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
  // (H,W,1) float32 coverage from the image's alpha channel (anti-aliased silhouettes, then
  // `rgb` is composited on white); undefined when the image has none.
  at::Tensor alpha;
  // (H,W) int64 covered_labels() of a training view, made once when it is loaded.
  at::Tensor covered;
};

struct TrainingData {
  std::vector<View> train;
  std::vector<View> test;
  double rig_radius = 1.5;  // mean distance of the training cameras to the world origin
};

// Metres that one pixel spans at `point` (world): the median over `views` of its camera-space
// depth over the focal length (the lower median for an even count).
double pixel_footprint(const std::vector<View>& views, geometry::Vec3 point);

// Area-averaged RGB and alpha, pixel-centre (nearest) labels; K scaled with the image.
View resize_view(const View& view, int longest_side);

// The view's tensors on `device`.
View to_device(const View& view, at::Device device);

// Loads every view of `dataset` (resolution 0: keep the data's own size).
TrainingData load_training_data(const io::Dataset& dataset, int resolution);

// The view's subject over `background` (3): (H,W,3). With alpha, the matte composites it
// (partly covered silhouette pixels blend with `background`); without, pixels with mask > 0.
at::Tensor on_background(const View& view, const at::Tensor& background);

// (H,W,1) float32: how much of each pixel the subject covers — alpha, or mask > 0 without it.
at::Tensor coverage(const View& view);

// (H,W) int64: the mask, where background pixels that alpha partly covers take the label of a
// foreground neighbour (within 2 pixels), so that soft silhouettes belong to a layer.
at::Tensor covered_labels(const View& view);

// (…) int64 label ids → (…, kNumLabels − 1) float32 indicators of labels 1..6 (background: all
// zeros). at::one_hot without its range check, which reads two scalars: a wait on a GPU.
at::Tensor label_indicators(const at::Tensor& labels);

}  // namespace dama::recon

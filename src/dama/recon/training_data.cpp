#include "dama/recon/training_data.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/core/labels.h"

namespace dama::recon {

namespace {

// An alpha channel that marks the masks' background transparent and their subject opaque (an
// opaque photo saved with an alpha channel is not one: its masks cut the subject out).
bool is_a_matte(const at::Tensor& alpha, const at::Tensor& mask) {
  const auto fg = mask > 0;
  const auto mean_over = [&](const at::Tensor& where) {
    const auto n = where.sum().item<double>();
    return n > 0 ? (alpha * where).sum().item<double>() / n : -1.0;
  };
  const double on_background = mean_over(~fg), on_subject = mean_over(fg);
  return on_background >= 0 && on_background < 0.5 && on_subject > 0.5;
}

}  // namespace

View resize_view(const View& view, int longest_side) {
  const int w = view.camera.width, h = view.camera.height;
  if (longest_side <= 0 || std::max(w, h) <= longest_side) return view;
  const double s = static_cast<double>(longest_side) / std::max(w, h);
  const int nw = std::max(1, static_cast<int>(std::lround(w * s)));
  const int nh = std::max(1, static_cast<int>(std::lround(h * s)));
  const double sx = static_cast<double>(nw) / w, sy = static_cast<double>(nh) / h;
  View out;
  out.camera = view.camera;
  out.camera.width = nw;
  out.camera.height = nh;
  for (int c = 0; c < 3; ++c) {
    out.camera.K[c] *= sx;
    out.camera.K[3 + c] *= sy;
  }
  const auto area_mean = [&](const at::Tensor& t) {
    return at::adaptive_avg_pool2d(t.permute({2, 0, 1}).unsqueeze(0), {nh, nw})
        .squeeze(0)
        .permute({1, 2, 0})
        .contiguous();
  };
  out.rgb = area_mean(view.rgb);  // composited on white, so averaging commutes with compositing
  if (view.alpha.defined()) out.alpha = area_mean(view.alpha);
  if (view.mask.defined()) {
    // The source pixel under each new pixel centre.
    const auto rows =
        ((at::arange(nh, at::kDouble) + 0.5) / sy).floor().clamp_max(h - 1).to(at::kLong);
    const auto cols =
        ((at::arange(nw, at::kDouble) + 0.5) / sx).floor().clamp_max(w - 1).to(at::kLong);
    out.mask = view.mask.index_select(0, rows).index_select(1, cols).contiguous();
  }
  return out;
}

View to_device(const View& view, at::Device device) {
  const auto on = [&](const at::Tensor& t) { return t.defined() ? t.to(device) : t; };
  return {view.camera, on(view.rgb), on(view.mask), on(view.alpha), on(view.covered)};
}

TrainingData load_training_data(const io::Dataset& dataset, int resolution) {
  TrainingData data;
  double radius = 0;
  for (int i = 0; i < static_cast<int>(dataset.views.size()); ++i) {
    const auto& dv = dataset.views[i];
    View v;
    v.camera = dv.camera;
    at::Tensor alpha;
    v.rgb = dataset.load_image(i, &alpha);
    if (!dv.mask.empty()) v.mask = dataset.load_mask(i).to(at::kLong);
    if (alpha.defined() && (!v.mask.defined() || is_a_matte(alpha, v.mask)))
      v.alpha = alpha.unsqueeze(2);
    v = resize_view(v, resolution);
    if (dv.split == "train") {
      require(v.mask.defined(), dataset.image_path(i).string(), "a training view needs a mask");
      radius += geometry::norm(v.camera.centre());
      v.covered = covered_labels(v);
      data.train.push_back(std::move(v));
    } else {
      data.test.push_back(std::move(v));
    }
  }
  require(!data.train.empty(), (dataset.root / "scene.json").string(), "no training views");
  data.rig_radius = radius / data.train.size();
  return data;
}

double pixel_footprint(const std::vector<View>& views, geometry::Vec3 point) {
  require(!views.empty(), "pixel footprint", "no views");
  std::vector<double> metres;
  for (const View& v : views) metres.push_back(v.camera.to_camera(point).z / v.camera.fx());
  const auto middle = metres.begin() + (metres.size() - 1) / 2;
  std::nth_element(metres.begin(), middle, metres.end());
  return *middle;
}

at::Tensor on_background(const View& view, const at::Tensor& background) {
  const auto bg = background.view({1, 1, 3});
  if (view.alpha.defined()) return view.rgb + (1 - view.alpha) * (bg - 1);  // rgb is on white
  const auto fg = (view.mask > 0).unsqueeze(2);
  return at::where(fg, view.rgb, bg.expand_as(view.rgb));
}

at::Tensor coverage(const View& view) {
  return view.alpha.defined() ? view.alpha : (view.mask > 0).unsqueeze(2).to(at::kFloat);
}

at::Tensor covered_labels(const View& view) {
  if (view.covered.defined()) return view.covered;
  if (!view.alpha.defined()) return view.mask;
  constexpr double kCovered = 0.5 / 255;  // below half an 8-bit step: uncovered
  auto labels = view.mask;
  const auto partly_covered = view.alpha.squeeze(2) > kCovered;
  for (int ring = 0; ring < 2; ++ring) {
    const auto neighbour =
        at::max_pool2d(labels.to(at::kFloat).view({1, 1, labels.size(0), labels.size(1)}), 3, 1, 1)
            .view_as(labels)
            .to(at::kLong);
    labels = at::where((labels == 0) & partly_covered, neighbour, labels);
  }
  return labels;
}

at::Tensor label_indicators(const at::Tensor& labels) {
  return (labels.unsqueeze(-1) == at::arange(1, kNumLabels, labels.options())).to(at::kFloat);
}

}  // namespace dama::recon

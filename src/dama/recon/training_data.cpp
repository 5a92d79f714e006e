#include "dama/recon/training_data.h"

#include <ATen/ATen.h>

#include <cmath>

#include "dama/core/error.h"

namespace dama::recon {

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
  out.rgb = at::adaptive_avg_pool2d(view.rgb.permute({2, 0, 1}).unsqueeze(0), {nh, nw})
                .squeeze(0)
                .permute({1, 2, 0})
                .contiguous();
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

TrainingData load_training_data(const io::Dataset& dataset, int resolution) {
  TrainingData data;
  double radius = 0;
  for (int i = 0; i < static_cast<int>(dataset.views.size()); ++i) {
    const auto& dv = dataset.views[i];
    View v;
    v.camera = dv.camera;
    v.rgb = dataset.load_image(i);
    if (!dv.mask.empty()) v.mask = dataset.load_mask(i).to(at::kLong);
    v = resize_view(v, resolution);
    if (dv.split == "train") {
      require(v.mask.defined(), dataset.image_path(i).string(), "a training view needs a mask");
      radius += geometry::norm(v.camera.centre());
      data.train.push_back(std::move(v));
    } else {
      data.test.push_back(std::move(v));
    }
  }
  require(!data.train.empty(), (dataset.root / "scene.json").string(), "no training views");
  data.rig_radius = radius / data.train.size();
  return data;
}

at::Tensor on_background(const View& view, const at::Tensor& background) {
  const auto fg = (view.mask > 0).unsqueeze(2);
  return at::where(fg, view.rgb, background.view({1, 1, 3}).expand_as(view.rgb));
}

}  // namespace dama::recon

#include "dama/recon/visual_hull.h"

#include <ATen/ATen.h>

#include <cmath>

namespace dama::recon {
namespace {

// Bilinear foreground coverage (P) of `view` at the projections of points (P,3), NaN where a
// point is behind the camera or projects outside the image.
at::Tensor foreground_coverage(const View& view, const at::Tensor& points) {
  const auto& cam = view.camera;
  const auto w2c = cam.world_to_camera_tensor();
  const auto pc = at::matmul(points, w2c.slice(0, 0, 3).slice(1, 0, 3).t()) +
                  w2c.slice(0, 0, 3).select(1, 3).view({1, 3});
  const auto z = pc.select(1, 2);
  // Pixel coordinates with pixel centres at integers.
  const auto x = pc.select(1, 0) / z * cam.fx() + cam.cx() - 0.5;
  const auto y = pc.select(1, 1) / z * cam.fy() + cam.cy() - 0.5;
  const auto seen = (z > 1e-6) & (x >= 0) & (y >= 0) & (x <= cam.width - 1) & (y <= cam.height - 1);
  const auto fg = (view.mask > 0).to(at::kFloat).contiguous().view({-1});
  const auto xc = x.clamp(0, cam.width - 1), yc = y.clamp(0, cam.height - 1);
  const auto x0 = xc.floor().clamp_max(cam.width - 2).to(at::kLong);
  const auto y0 = yc.floor().clamp_max(cam.height - 2).to(at::kLong);
  const auto fx = xc - x0.to(at::kFloat), fy = yc - y0.to(at::kFloat);
  auto at_px = [&](const at::Tensor& yy, const at::Tensor& xx) {
    return fg.index_select(0, (yy * cam.width + xx).view({-1}));
  };
  const auto c = (1 - fy) * ((1 - fx) * at_px(y0, x0) + fx * at_px(y0, x0 + 1)) +
                 fy * ((1 - fx) * at_px(y0 + 1, x0) + fx * at_px(y0 + 1, x0 + 1));
  return at::where(seen, c, at::full_like(c, std::nan("")));
}

}  // namespace

at::Tensor inside_foreground_hull(const std::vector<View>& views, const at::Tensor& points) {
  auto inside = at::ones({points.size(0)}, at::kBool);
  const auto p = points.detach().to(at::kFloat);
  for (const auto& v : views) {
    if (!v.mask.defined()) continue;
    const auto c = foreground_coverage(v, p);
    inside = inside & (at::isnan(c) | (c >= 0.5));
  }
  return inside;
}

at::Tensor hull_heights(const std::vector<View>& views, const at::Tensor& origins,
                        const at::Tensor& directions, const geometry::MeshDistance& body,
                        const HullRayOptions& o) {
  const auto p0 = origins.detach().to(at::kFloat), d = directions.detach().to(at::kFloat);
  const std::int64_t m = p0.size(0);
  auto height = at::zeros({m});
  auto active = at::ones({m}, at::kBool);
  auto last_distance = at::zeros({m});
  const int steps = static_cast<int>(std::floor(o.max_height / o.step + 1e-9));
  for (int k = 1; k <= steps && active.any().item<bool>(); ++k) {
    const auto idx = active.nonzero().view(-1);
    const double t = k * o.step;
    const auto q = p0.index_select(0, idx) + t * d.index_select(0, idx);
    const auto dist = body.distance(q);
    const auto ok =
        inside_foreground_hull(views, q) & (dist + 1e-5 >= last_distance.index_select(0, idx));
    height.index_put_({idx.masked_select(ok)}, static_cast<float>(t));
    last_distance.index_put_({idx}, dist);
    active.index_put_({idx.masked_select(~ok)}, false);
  }
  return height;
}

}  // namespace dama::recon

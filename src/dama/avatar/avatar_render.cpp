#include "dama/avatar/avatar_render.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/io/splat_ply.h"

namespace dama::avatar {

AvatarRender render_avatar(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                           const geometry::Camera& camera, const std::vector<int>& layers,
                           const std::array<float, 3>& background, at::Device device) {
  at::NoGradGuard no_grad;
  const AvatarSplats s = avatar_splats(avatar, surface, layers);
  AvatarRender out;
  const auto bg = at::tensor(std::vector<float>(background.begin(), background.end()));
  if (!s.colors.defined()) {
    out.rgb = bg.view({1, 1, 3}).expand({camera.height, camera.width, 3}).clone();
    out.alpha = at::zeros({camera.height, camera.width, 1});
    out.labels = at::zeros({camera.height, camera.width}, at::kByte);
    return out;
  }
  // Channels: RGB, then one indicator per label 0..6 (a layer without a label, like the 2DGS
  // baseline's, has label 0 and draws background labels).
  constexpr int kClasses = kNumLabels;
  std::vector<std::int64_t> label_of_layer;
  for (const auto& l : avatar.layers) label_of_layer.push_back(l.label);
  const auto labels = at::tensor(label_of_layer, at::kLong).index_select(0, s.layer_of);
  const auto features = at::cat({s.colors, at::one_hot(labels, kClasses).to(at::kFloat)}, 1);
  render::RasterSettings rs;
  rs.background = at::cat({bg, at::zeros({kClasses})});
  const auto on = [&](const at::Tensor& t) { return t.to(device); };
  const auto r = render::rasterize({on(s.geometry.means), on(s.geometry.quats),
                                    on(s.geometry.scales), on(s.geometry.opacities), on(features)},
                                   camera, rs);
  const auto rendered = r.features.cpu(), alpha = r.alpha.cpu();
  out.rgb = rendered.slice(2, 0, 3).clamp(0, 1).contiguous();
  out.alpha = alpha;
  const auto weights = rendered.slice(2, 3);
  out.labels =
      at::where(alpha.squeeze(2) > 0.5, weights.argmax(2), at::zeros({}, at::kLong)).to(at::kByte);
  return out;
}

geometry::Camera framing_camera(const at::Tensor& points, const ViewSpec& spec,
                                const std::string& name) {
  require(points.dim() == 2 && points.size(0) > 0 && points.size(1) == 3, "framing_camera",
          "needs a non-empty (N,3) point set");
  const auto p = points.detach().to(at::kDouble);
  const auto lo = std::get<0>(p.min(0)), hi = std::get<0>(p.max(0));
  const auto centre = (lo + hi) / 2;
  const double radius = ((hi - lo) / 2).norm().item<double>();
  const double pi = 3.14159265358979323846;
  const double half_x = spec.fov_x_deg * pi / 360;
  const double half_y = std::atan(std::tan(half_x) * spec.height / spec.width);
  const double distance = radius * spec.margin / std::sin(std::min(half_x, half_y));
  const double az = spec.azimuth_deg * pi / 180, el = spec.elevation_deg * pi / 180;
  const geometry::Vec3 target{centre[0].item<double>(), centre[1].item<double>(),
                              centre[2].item<double>()};
  const geometry::Vec3 eye{target.x + distance * std::cos(el) * std::sin(az),
                           target.y + distance * std::sin(el),
                           target.z + distance * std::cos(el) * std::cos(az)};
  return geometry::look_at(eye, target, {0, 1, 0}, spec.fov_x_deg, spec.width, spec.height, name);
}

void export_splats(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                   const std::filesystem::path& dir) {
  at::NoGradGuard no_grad;
  auto cloud = [&](const std::vector<int>& layers) {
    const AvatarSplats s = avatar_splats(avatar, surface, layers);
    return io::SplatCloud{s.geometry.means, s.geometry.quats, s.geometry.scales,
                          s.geometry.opacities, s.colors.clamp(0, 1)};
  };
  for (int i = 0; i < static_cast<int>(avatar.layers.size()); ++i) {
    if (avatar.layers[i].gaussians.size() == 0) continue;
    io::write_splat_ply(dir / (avatar.layers[i].name + ".ply"), cloud({i}));
  }
  if (avatar.num_gaussians() > 0) io::write_splat_ply(dir / "full.ply", cloud({}));
}

}  // namespace dama::avatar

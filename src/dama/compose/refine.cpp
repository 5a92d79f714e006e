#include "dama/compose/refine.h"

#include <ATen/ATen.h>

#include <chrono>

#include "dama/avatar/avatar_render.h"
#include "dama/core/error.h"
#include "dama/core/progress.h"
#include "dama/recon/stage_common.h"
#include "dama/render/rasterize.h"

namespace dama::compose {
namespace {

constexpr int kRefineStage = 100;  // stream id of the refinement's per-iteration randomness

struct ReferenceView {
  geometry::Camera camera;
  at::Tensor premultiplied;  // (H,W,3) the reference layer alone on black
  at::Tensor alpha;          // (H,W,1)
  at::Tensor mask;           // (H,W,1) the reference layer white, the layers above it black
};

std::vector<geometry::Camera> refine_cameras(const model::AnchorSurface& s,
                                             const RefineOptions& o) {
  static const double elevations[] = {0.0, 30.0, -20.0};
  std::vector<geometry::Camera> cams;
  for (int v = 0; v < o.views; ++v) {
    avatar::ViewSpec view;
    view.azimuth_deg = 360.0 * v / o.views;
    view.elevation_deg = elevations[v % 3];
    view.width = view.height = o.resolution;
    cams.push_back(avatar::framing_camera(s.vertices, view, "refine_" + std::to_string(v)));
  }
  return cams;
}

// (n,1) float32 of `value` on `device`.
at::Tensor indicator(std::int64_t n, float value, at::Device device) {
  return at::full({n, 1}, value, at::device(device));
}

render::RenderResult draw(const std::vector<model::GaussianGeometry>& parts,
                          const std::vector<at::Tensor>& features, const geometry::Camera& cam,
                          const at::Tensor& background) {
  render::RasterSettings rs;
  rs.background = background;
  return render::rasterize(recon::make_splats(parts, features), cam, rs);
}

// The Gaussians of the layers other than the refined one, on the loop's device: all of them
// (drawn black in the mask) and those above it (drawn black in the reference mask).
struct FixedLayers {
  model::GaussianGeometry others, above;
  std::int64_t num_others = 0, num_above = 0;
};

std::vector<ReferenceView> reference_views(const model::AnchoredGaussians& reference,
                                           const FixedLayers& fixed, const model::AnchorSurface& s,
                                           const std::vector<geometry::Camera>& cameras) {
  at::NoGradGuard no_grad;
  const at::Device device = s.vertices.device();
  const auto geo = model::to_world(reference, s);
  std::vector<ReferenceView> views;
  for (const auto& cam : cameras) {
    ReferenceView v;
    v.camera = cam;
    const auto alone = draw({geo}, {reference.features}, cam, at::zeros({3}, at::device(device)));
    v.premultiplied = alone.features;
    v.alpha = alone.alpha;
    std::vector<model::GaussianGeometry> parts = {geo};
    std::vector<at::Tensor> features = {indicator(reference.size(), 1, device)};
    if (fixed.num_above > 0) {
      parts.push_back(fixed.above);
      features.push_back(indicator(fixed.num_above, 0, device));
    }
    v.mask = draw(parts, features, cam, at::zeros({1}, at::device(device))).features;
    views.push_back(std::move(v));
  }
  return views;
}

std::vector<int> layer_indices(const avatar::LayeredAvatar& a, int from, int to, int skip) {
  std::vector<int> out;
  for (int i = from; i < to; ++i) {
    if (i != skip && a.layers[i].gaussians.size() > 0) out.push_back(i);
  }
  return out;
}

// The loop of refine_layer on the device where `surface` is: `g` (there too) is optimised in
// place; `reference` and `fixed` are there as well. Fills the report's losses.
void refine_on_device(model::AnchoredGaussians& g, const std::string& name,
                      const model::AnchoredGaussians& reference, const FixedLayers& fixed,
                      const model::AnchorSurface& surface,
                      const std::vector<geometry::Camera>& cameras, double lr_position,
                      const RefineOptions& o, RefineReport& report) {
  const at::Device device = surface.vertices.device();
  const std::vector<ReferenceView> views = reference_views(reference, fixed, surface, cameras);
  recon::StageOptimizer opt(recon::position_groups(g, lr_position), o.iterations);
  const at::Tensor colors = g.features.detach();
  // L_c + w·L_m of view v on `background`.
  auto view_loss = [&](const ReferenceView& v, const at::Tensor& background) {
    const model::GaussianGeometry geo = model::to_world(g, surface);
    const at::Tensor rgb = draw({geo}, {colors}, v.camera, background).features;
    const at::Tensor target = v.premultiplied + (1 - v.alpha) * background;
    std::vector<model::GaussianGeometry> parts = {geo};
    std::vector<at::Tensor> features = {indicator(g.size(), 1, device)};
    if (fixed.num_others > 0) {
      parts.push_back(fixed.others);
      features.push_back(indicator(fixed.num_others, 0, device));
    }
    const at::Tensor mask =
        draw(parts, features, v.camera, at::zeros({1}, at::device(device))).features;
    return (rgb - target).abs().mean() + o.mask_weight * (mask - v.mask).abs().mean();
  };
  // Over every view on grey, the same before and after.
  auto all_views_loss = [&] {
    at::NoGradGuard no_grad;
    const auto grey = at::full({3}, 0.5f, at::device(device));
    double sum = 0;
    for (const auto& v : views) sum += view_loss(v, grey).item<double>();
    return sum / static_cast<double>(views.size());
  };
  report.loss_before = all_views_loss();
  ProgressBar bar("refine: " + name, o.iterations);
  for (int it = 0; it < o.iterations; ++it) {
    Rng rng = recon::iteration_rng(o.seed, kRefineStage, it);
    const ReferenceView& v = views[rng.integer(0, o.views - 1)];
    const at::Tensor background = recon::random_vector(rng, 3, device);
    opt.zero_grad();
    const at::Tensor loss = view_loss(v, background);
    loss.backward();
    opt.step(it);
    bar.update(it + 1, [&]() -> ProgressBar::Values { return {{"loss", loss.item<double>()}}; });
  }
  bar.finish();
  report.loss_after = all_views_loss();
  report.iterations = o.iterations;
}

}  // namespace

RefineReport refine_layer(avatar::LayeredAvatar& avatar, int layer,
                          const model::AnchoredGaussians& reference,
                          const model::AnchorSurface& surface, const RefineOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  require(layer >= 0 && layer < static_cast<int>(avatar.layers.size()), "refine",
          "layer index out of range");
  auto& g = avatar.layers[layer].gaussians;
  require(g.mean_param != model::MeanParam::kFree, "refine",
          "free-position layers have no barycentrics and offsets to refine");
  require(reference.size() == g.size() && at::equal(reference.face_id, g.face_id), "refine",
          "the reference must hold the same Gaussians on the same faces");
  require(o.iterations >= 0 && o.views > 0 && o.resolution > 0, "refine",
          "needs iterations ≥ 0, views ≥ 1 and a resolution ≥ 1");
  const at::Device device = render::select_device(o.device);
  RefineReport report;
  if (g.size() == 0 || o.iterations == 0) return report;
  const int n = static_cast<int>(avatar.layers.size());
  // (avatar_splats takes an empty list as "every layer", so empty selections stay empty here.)
  auto geometry_of = [&](const std::vector<int>& ids) {
    if (ids.empty()) return model::GaussianGeometry{};
    return model::to_device(avatar::avatar_splats(avatar, surface, ids).geometry, device);
  };
  FixedLayers fixed;
  fixed.others = geometry_of(layer_indices(avatar, 0, n, layer));
  fixed.above = geometry_of(layer_indices(avatar, layer + 1, n, -1));
  fixed.num_others = fixed.others.means.defined() ? fixed.others.means.size(0) : 0;
  fixed.num_above = fixed.above.means.defined() ? fixed.above.means.size(0) : 0;
  const std::vector<geometry::Camera> cameras = refine_cameras(surface, o);
  const geometry::Vec3 eye = cameras[0].centre();
  const auto centre =
      (std::get<0>(surface.vertices.min(0)) + std::get<0>(surface.vertices.max(0))) / 2;
  const double distance = (at::tensor({eye.x, eye.y, eye.z}, at::kDouble) - centre.to(at::kDouble))
                              .norm()
                              .item<double>();
  const at::Tensor start_bary = model::barycentrics(g).detach();

  model::AnchoredGaussians here = model::to_device(g, device);
  refine_on_device(here, avatar.layers[layer].name, model::to_device(reference, device), fixed,
                   model::to_device(surface, device), cameras, o.lr_position * distance, o, report);
  g = model::to_device(here, at::kCPU);
  {
    at::NoGradGuard no_grad;
    const auto moved =
        model::surface_points(g, surface) -
        at::einsum(
            "nk,nkc->nc",
            {start_bary, surface.vertices.index({surface.faces.index_select(0, g.face_id)})});
    report.mean_bary_shift_mm = 1000.0 * moved.norm(2, 1).mean().item<double>();
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

Json to_json(const RefineReport& r) {
  return {{"iterations", r.iterations},
          {"loss_before", r.loss_before},
          {"loss_after", r.loss_after},
          {"mean_in_face_shift_mm", r.mean_bary_shift_mm},
          {"seconds", r.seconds}};
}

}  // namespace dama::compose

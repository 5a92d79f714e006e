#include "dama/compose/transfer.h"

#include <ATen/ATen.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

#include "dama/avatar/avatar_render.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/io/image.h"
#include "dama/render/rasterize.h"

namespace fs = std::filesystem;

namespace dama::compose {
namespace {

// <stem>_front.png and <stem>_back.png framed on `focus` (N,3), the moved layer's points,
// rendered on `device`.
void write_previews(const fs::path& dir, const std::string& stem, const avatar::LayeredAvatar& a,
                    const model::AnchorSurface& s, const at::Tensor& focus, at::Device device) {
  avatar::ViewSpec view;
  view.elevation_deg = 10;
  view.margin = 1.4;
  for (const auto& [side, azimuth] :
       {std::pair<const char*, double>{"front", 20.0}, {"back", 160.0}}) {
    view.azimuth_deg = azimuth;
    io::write_png(dir / (stem + "_" + side + ".png"),
                  avatar::render_avatar(a, s, avatar::framing_camera(focus, view), {},
                                        {1.f, 1.f, 1.f}, device)
                      .rgb);
  }
}

}  // namespace

ComposeReport restack_and_refine(avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                                 const std::vector<std::string>& refine,
                                 const RefineOptions& options, double gap) {
  require(std::isfinite(gap) && gap >= 0, "--gap-mm", "the stacking gap must be ≥ 0");
  if (!refine.empty()) render::select_device(options.device);  // refused before any change
  const model::PosedRig posed = model::pose_rig(rig, avatar.body.params);
  std::map<std::string, model::AnchoredGaussians> before;
  for (const auto& name : refine) {
    const int i = avatar.find(name);
    require(i >= 0, "--refine", "no layer '" + name + "' to refine");
    before[name] = copy_gaussians(avatar.layers[i].gaussians);
  }
  avatar::restack(avatar, posed.surface, gap);
  ComposeReport report;
  for (const auto& name : refine) {
    const int i = avatar.find(name);
    if (avatar.layers[i].gaussians.mean_param == model::MeanParam::kFree) {
      log_warn("layer '", name, "' has free positions: nothing to refine");
      continue;
    }
    report.refined.emplace_back(name,
                                refine_layer(avatar, i, before.at(name), posed.surface, options));
  }
  if (!refine.empty()) avatar::restack(avatar, posed.surface, gap);
  // Restacking raises layers (by the gap, or onto a thicker layer below): keep them out of other
  // body parts as reconstruction does.
  avatar::keep_clear_of_the_body(avatar, posed);
  if (const std::int64_t dropped = avatar::drop_gaussians_inside_the_body(avatar, posed))
    log_warn("removed ", dropped, " Gaussians anchored where the body folds into itself");
  report.check = eval::check_pose(avatar, rig, posed);
  return report;
}

TransferResult transfer_layer(const avatar::LayeredAvatar& source, avatar::LayeredAvatar& target,
                              const model::BodyRig& rig, const TransferOptions& o) {
  require_same_topology(source, target, "transfer");
  const at::Device device = render::select_device(o.refine_options.device);
  const int from = source.find(o.layer);
  require(from >= 0, "--layer", "the source avatar has no layer '" + o.layer + "'");
  for (const auto& name : o.replace) remove_layer(target, name);
  avatar::Layer layer = source.layers[from];
  layer.gaussians = copy_gaussians(layer.gaussians);
  layer.name = o.name.empty() ? unique_layer_name(target, layer.name) : o.name;
  const std::int64_t faces = rig.fine.num_faces();
  require(layer.gaussians.size() == 0 || layer.gaussians.face_id.max().item<std::int64_t>() < faces,
          "transfer",
          "the layer's face ids exceed the target body's " + std::to_string(faces) + " faces");
  const auto surface = model::pose_rig(rig, target.body.params).surface;
  const at::Tensor focus = model::means(layer.gaussians, surface);
  if (!o.previews.empty()) {
    fs::create_directories(o.previews);
    avatar::LayeredAvatar naive = target;
    naive.layers.push_back(layer);
    write_previews(o.previews, "naive", naive, surface, focus, device);
  }
  insert_layer(target, layer, -1);
  if (!o.order.empty()) reorder_layers(target, o.order);
  TransferResult r;
  r.name = layer.name;
  if (!o.previews.empty()) {
    avatar::LayeredAvatar stacked = target;
    avatar::restack(stacked, surface, o.gap);
    write_previews(o.previews, "stacked", stacked, surface, focus, device);
  }
  r.report = restack_and_refine(
      target, rig, o.refine ? std::vector<std::string>{r.name} : std::vector<std::string>{},
      o.refine_options, o.gap);
  if (!o.previews.empty()) {
    write_previews(o.previews, "refined", target, surface, focus, device);
  }
  return r;
}

Json to_json(const ComposeReport& r) {
  Json refined = Json::object();
  for (const auto& [name, rr] : r.refined) refined[name] = to_json(rr);
  return {{"refined", refined}, {"check", eval::to_json(r.check)}};
}

std::string layer_table(const ComposeReport& r) {
  std::ostringstream out;
  out << eval::summary(r.check) << "\n";
  char buf[200];
  for (const auto& l : r.check.layers) {
    std::snprintf(
        buf, sizeof buf,
        "  %-10s %8lld Gaussians, %8lld over lower layers, below them: %.2f %% (offsets), "
        "%.2f %% (heights)\n",
        l.layer.c_str(), static_cast<long long>(l.gaussians), static_cast<long long>(l.over_lower),
        l.offset_violation_percent, l.height_violation_percent);
    out << buf;
  }
  for (const auto& [name, rr] : r.refined) {
    std::snprintf(buf, sizeof buf,
                  "  refined %s: %d iterations, loss %.4f → %.4f, in-face shift %.2f mm, %.1f s\n",
                  name.c_str(), rr.iterations, rr.loss_before, rr.loss_after, rr.mean_bary_shift_mm,
                  rr.seconds);
    out << buf;
  }
  return out.str();
}

}  // namespace dama::compose

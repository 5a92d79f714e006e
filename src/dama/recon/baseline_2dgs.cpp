// The plain 2DGS baseline: free surfels (no anchoring offsets, no labels, no layers) trained on
// the same views with RGB, alpha and depth–normal losses only.
#include <ATen/ATen.h>

#include "dama/core/labels.h"
#include "dama/core/progress.h"
#include "dama/recon/stage_common.h"
#include "dama/recon/stages.h"

namespace dama::recon {

avatar::LayeredAvatar fit_plain_2dgs(const StageContext& ctx, const Stage3Config& cfg,
                                     int iterations) {
  const at::Device device = ctx.loop.device;
  const auto& surface = ctx.loop.posed;
  model::InitOptions init;
  init.mean_param = model::MeanParam::kFree;
  init.copies_per_face = cfg.copies_garment;
  init.scale_factor = 1.0f / std::sqrt(static_cast<float>(cfg.copies_garment));
  init.feature_value = 0.5f;
  init.opacity = 0.5f;  // 2DGS starts semi-transparent and learns opacity
  auto g = model::init_on_faces(at::arange(surface.faces.size(0), at::kLong), ctx.posed.surface,
                                ctx.posed.face_half_extents, init);
  g = model::to_device(g, device);
  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups = position_groups(g, pos_lr);
  groups.insert(groups.end(), {{"rot_rel", &g.rot_rel, cfg.lr_rotation},
                               {"log_scale", &g.log_scale, cfg.lr_scale},
                               {"opacity", &g.opacity_logit, cfg.lr_opacity},
                               {"color", &g.features, cfg.lr_color}});
  const auto named = named_tensors(groups);
  if (!ctx.checkpoints->restore_finished("baseline_2dgs", named)) {
    StageOptimizer opt(groups, iterations);
    const int start = ctx.checkpoints->restore("baseline_2dgs", opt);
    const LoopDraws draws = draw_iterations(ctx, 500, start, iterations, 3);
    ProgressBar bar("2DGS baseline", iterations);
    for (int it = start; it < iterations; ++it) {
      const View& view = draws.view(it);
      const auto bg = draws.values_at(it);
      const auto w = model::to_world(g, surface);
      render::RasterSettings rs;
      rs.background = bg;
      const auto r =
          render::rasterize({w.means, w.quats, w.scales, w.opacities, g.features}, view.camera, rs);
      const auto l_c = (r.features - on_background(view, bg)).abs().mean();
      const auto l_a = (r.alpha - coverage(view)).abs().mean();
      const auto loss =
          cfg.lambda_color * l_c + l_a + cfg.lambda_normal * depth_normal_loss(r, view.camera);
      opt.zero_grad();
      loss.backward();
      opt.step(it);
      bar.update(it + 1, [&]() -> ProgressBar::Values {
        return {{"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}};
      });
      if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < iterations)
        ctx.checkpoints->save("baseline_2dgs", it + 1, opt);
    }
    bar.finish();
    detach_to_cpu(groups);
    ctx.checkpoints->save_finished("baseline_2dgs", named);
  }
  avatar::LayeredAvatar out;
  out.layers.push_back({"2dgs", kBackground, model::to_device(g, at::kCPU)});
  return out;
}

}  // namespace dama::recon

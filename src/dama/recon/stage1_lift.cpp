// Stage 1: lifting 2D label masks onto one anchored Gaussian per anchor face.
#include <ATen/ATen.h>

#include <algorithm>

#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/geometry/knn.h"
#include "dama/losses/anchored_losses.h"
#include "dama/recon/stage_common.h"
#include "dama/recon/stages.h"

namespace dama::recon {
namespace {

constexpr int kClasses = kNumLabels - 1;  // labels 1..6; background is "no Gaussian"

// k nearest anchor-face centres of each face (itself excluded): (F,min(k, F−1)) int64. Never
// the index's −1 for "fewer points than asked": on a CUDA device an index_select of it is a
// device-side assert, which leaves the process's CUDA context unusable.
at::Tensor face_neighbours(const at::Tensor& centres, int k) {
  const geometry::PointIndex index(centres);
  const int64_t count = std::min<int64_t>(k, centres.size(0) - 1) + 1;
  return index.knn(centres, count).first.slice(1, 1).contiguous();
}

}  // namespace

LiftedLabels lift_labels(const StageContext& ctx, const Stage1Config& cfg,
                         const std::string& mean_param) {
  const at::Device device = ctx.loop.device;
  const std::int64_t nf = ctx.posed.surface.faces.size(0);
  const auto all_faces = at::arange(nf, at::kLong);
  model::InitOptions init;
  init.feature_channels = kClasses;
  init.feature_value = -5.f;
  LiftedLabels out;
  auto& seg = out.gaussians;
  seg = model::init_on_faces(all_faces, ctx.posed.surface, ctx.posed.face_half_extents, init);
  seg.features.select(1, kSkin - 1).fill_(5.f);
  seg =
      model::convert_mean_param(seg, ctx.posed.surface, model::mean_param_from_string(mean_param));
  seg = model::to_device(seg, device);
  const auto& surface = ctx.loop.posed;
  const model::GaussianGeometry body = model::face_surfels(surface, ctx.loop.face_half_extents);
  const auto neighbours =
      face_neighbours(ctx.posed.surface.face_centres, cfg.neighbours).to(device);

  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups = position_groups(seg, pos_lr);
  groups.push_back({"rot_rel", &seg.rot_rel, cfg.lr_rotation});
  groups.push_back({"log_scale", &seg.log_scale, cfg.lr_scale});
  groups.push_back({"logits", &seg.features, cfg.lr_logits});
  const auto finished = named_tensors(groups);

  if (!ctx.checkpoints->restore_finished("stage1", finished)) {
    StageOptimizer opt(groups, cfg.iterations);
    const int start = ctx.checkpoints->restore("stage1", opt);
    const int smooth_from = static_cast<int>(cfg.label_smoothness_from * cfg.iterations);
    const LoopDraws draws = draw_iterations(ctx, 1, start, cfg.iterations, kClasses);
    ProgressBar bar("stage 1: label lifting", cfg.iterations);
    for (int it = start; it < cfg.iterations; ++it) {
      const View& view = draws.view(it);
      const auto body_labels = draws.values_at(it);
      const auto r =
          render::rasterize(make_splats({model::to_world(seg, surface), body},
                                        {at::softmax(seg.features, 1),
                                         body_labels.view({1, kClasses}).expand({nf, kClasses})}),
                            view.camera);
      const auto l_c = (r.features - label_indicators(view.mask)).abs().mean();
      const auto l_s = losses::scale_prior(seg.log_scale, ctx.loop.face_half_extents);
      const auto l_n = depth_normal_loss(r, view.camera);
      auto loss = cfg.lambda_color * l_c + cfg.lambda_scale * l_s + cfg.lambda_normal * l_n;
      if (it >= smooth_from)
        loss = loss + cfg.lambda_label * losses::label_smoothness(seg.features, neighbours);
      opt.zero_grad();
      loss.backward();
      opt.step(it);
      bar.update(it + 1, [&]() -> ProgressBar::Values {
        return {{"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}};
      });
      if (it + 1 == cfg.iterations) out.final_loss = loss.item<double>();
      if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < cfg.iterations)
        ctx.checkpoints->save("stage1", it + 1, opt);
    }
    bar.finish();
    detach_to_cpu(groups);
    ctx.checkpoints->save_finished("stage1", finished);
  }
  seg = model::to_device(seg, at::kCPU);
  out.face_labels = seg.features.argmax(1) + 1;
  return out;
}

}  // namespace dama::recon

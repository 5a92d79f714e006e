// Stage 3: per-layer geometry and appearance under masked RGB, then a joint refinement of the
// garment positions on the full composite.
#include <ATen/ATen.h>

#include <algorithm>

#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/geometry/rotation.h"
#include "dama/losses/anchored_losses.h"
#include "dama/losses/regularisers.h"
#include "dama/recon/stage_common.h"
#include "dama/recon/stages.h"

namespace dama::recon {
namespace {

bool is_garment(int label) {
  return label == kShoes || label == kUpper || label == kLower || label == kOuter;
}

model::AnchoredGaussians select(const model::AnchoredGaussians& g, const at::Tensor& idx) {
  model::AnchoredGaussians out;
  out.mean_param = g.mean_param;
  auto pick = [&](const at::Tensor& t) {
    return t.defined() ? t.detach().index_select(0, idx).clone() : t;
  };
  out.face_id = pick(g.face_id);
  out.bary_logits = pick(g.bary_logits);
  out.offset_raw = pick(g.offset_raw);
  out.offset_base = pick(g.offset_base);
  out.local_xyz = pick(g.local_xyz);
  out.rot_rel = pick(g.rot_rel);
  out.log_scale = pick(g.log_scale);
  out.opacity_logit = pick(g.opacity_logit);
  out.features = pick(g.features);
  return out;
}

// `copies` Gaussians per face of `faces`, started from the stage-1 Gaussian of each face at
// distinct barycentric positions (scales shrunk so the copies tile the face), grey colour.
model::AnchoredGaussians seed_layer(const LiftedLabels& lifted, const model::AnchorSurface& surface,
                                    const at::Tensor& faces, int copies) {
  auto g = select(lifted.gaussians, faces.repeat_interleave(copies));
  if (copies > 1) {
    const auto b = model::copy_barycentrics(copies).repeat({faces.size(0), 1});
    if (g.mean_param == model::MeanParam::kFree) {
      // Shift each copy in its face's plane by (surface point at b − surface point at the
      // centroid).
      at::NoGradGuard no_grad;
      const auto q = surface.face_quats.index_select(0, g.face_id);
      auto at_b = g;
      at_b.mean_param = model::MeanParam::kPositive;
      at_b.bary_logits = at::log(b);
      const auto shift =
          model::surface_points(at_b, surface) - surface.face_centres.index_select(0, g.face_id);
      g.local_xyz = g.local_xyz + geometry::quat_rotate(geometry::quat_conjugate(q), shift);
    }
    g.bary_logits = at::log(b);
    g.log_scale = g.log_scale - 0.5 * std::log(static_cast<double>(copies));
  }
  g.features = at::full({g.size(), 3}, 0.5f);
  return g;
}

struct LayerState {
  int label;
  model::AnchoredGaussians g;
};

void fit_one_layer(const StageContext& ctx, const Stage3Config& cfg, LayerState& layer,
                   const std::vector<const model::AnchoredGaussians*>& others) {
  auto& g = layer.g;
  const auto& surface = ctx.posed.surface;
  const std::string stage = "stage3_" + label_name(layer.label);
  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups = position_groups(g, pos_lr, "");
  groups.push_back({"rot_rel", &g.rot_rel, cfg.lr_rotation});
  groups.push_back({"log_scale", &g.log_scale, cfg.lr_scale});
  groups.push_back({"color", &g.features, cfg.lr_color});
  if (ctx.checkpoints->restore_finished(stage, named_tensors(groups))) return;

  std::vector<model::GaussianGeometry> other_geometry;
  std::int64_t other_count = 0;
  for (const auto* o : others) {
    other_geometry.push_back(model::to_world(*o, surface));
    other_count += o->size();
  }
  const auto canonical_centres = ctx.canonical.surface.face_centres.index_select(0, g.face_id);
  StageOptimizer opt(groups, cfg.iterations_per_layer);
  const int start = ctx.checkpoints->restore(stage, opt);
  ProgressBar bar("stage 3: layer " + label_name(layer.label), cfg.iterations_per_layer);
  for (int it = start; it < cfg.iterations_per_layer; ++it) {
    Rng rng = iteration_rng(ctx.seed, 300 + layer.label, it);
    const View& view =
        ctx.data->train[rng.integer(0, static_cast<std::int64_t>(ctx.data->train.size()) - 1)];
    const auto bg = random_vector(rng, 3);
    std::vector<model::GaussianGeometry> parts = {model::to_world(g, surface)};
    parts.insert(parts.end(), other_geometry.begin(), other_geometry.end());
    const auto own = at::cat({g.features, at::ones({g.size(), 1})}, 1);
    const auto hidden = at::cat({bg, at::zeros({1})}).view({1, 4}).expand({other_count, 4});
    render::RasterSettings rs;
    rs.background = at::cat({bg, at::zeros({1})});
    const auto r = render::rasterize(make_splats(parts, {own, hidden}), view.camera, rs);
    const auto in_layer = (view.mask == layer.label).unsqueeze(2);
    const auto target_rgb = at::where(in_layer, view.rgb, bg.view({1, 1, 3}).expand_as(view.rgb));
    const auto l_c = (r.features.slice(2, 0, 3) - target_rgb).abs().mean();
    const auto l_m = (r.features.slice(2, 3, 4) - in_layer.to(at::kFloat)).abs().mean();
    const auto l_s = is_garment(layer.label)
                         ? cfg.lambda_thin * losses::thin_scale(g.log_scale, cfg.thin_scale)
                         : cfg.lambda_aniso * losses::anisotropy_loss(at::exp(g.log_scale), 1.0);
    const auto l_d =
        losses::canonical_distance(model::means(g, ctx.canonical.surface), canonical_centres);
    const auto l_r = losses::rotation_prior(g.rot_rel);
    const auto loss = cfg.lambda_color * l_c + cfg.lambda_mask * l_m + l_s +
                      cfg.lambda_normal * depth_normal_loss(r, view.camera) +
                      cfg.lambda_distance * l_d + cfg.lambda_rotation * l_r;
    opt.zero_grad();
    loss.backward();
    opt.step(it);
    bar.update(
        it + 1,
        {{"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}, {"L_m", l_m.item<double>()}});
    if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < cfg.iterations_per_layer)
      ctx.checkpoints->save(stage, it + 1, opt);
  }
  bar.finish();
  detach_all(groups);
  ctx.checkpoints->save_finished(stage, named_tensors(groups));
}

void refine_jointly(const StageContext& ctx, const Stage3Config& cfg,
                    std::vector<LayerState>& layers) {
  if (cfg.joint_iterations <= 0) return;
  const auto& surface = ctx.posed.surface;
  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups;
  for (auto& l : layers) {
    if (!is_garment(l.label)) continue;
    auto p = position_groups(l.g, pos_lr, label_name(l.label) + "_");
    groups.insert(groups.end(), p.begin(), p.end());
  }
  if (groups.empty()) return;
  if (ctx.checkpoints->restore_finished("stage3_joint", named_tensors(groups))) return;
  StageOptimizer opt(groups, cfg.joint_iterations);
  const int start = ctx.checkpoints->restore("stage3_joint", opt);
  constexpr int kClasses = kNumLabels - 1;
  std::vector<at::Tensor> features;
  for (const auto& l : layers) {
    const auto onehot =
        at::one_hot(at::full({l.g.size()}, l.label - 1, at::kLong), kClasses).to(at::kFloat);
    features.push_back(at::cat({l.g.features, onehot}, 1));
  }
  ProgressBar bar("stage 3: joint refinement", cfg.joint_iterations);
  for (int it = start; it < cfg.joint_iterations; ++it) {
    Rng rng = iteration_rng(ctx.seed, 399, it);
    const View& view =
        ctx.data->train[rng.integer(0, static_cast<std::int64_t>(ctx.data->train.size()) - 1)];
    const auto bg = random_vector(rng, 3);
    std::vector<model::GaussianGeometry> parts;
    for (const auto& l : layers) parts.push_back(model::to_world(l.g, surface));
    render::RasterSettings rs;
    rs.background = at::cat({bg, at::zeros({kClasses})});
    const auto r = render::rasterize(make_splats(parts, features), view.camera, rs);
    const auto l_c = (r.features.slice(2, 0, 3) - on_background(view, bg)).abs().mean();
    const auto target_labels = at::one_hot(view.mask, kNumLabels).slice(2, 1).to(at::kFloat);
    const auto l_m = (r.features.slice(2, 3) - target_labels).abs().mean();
    const auto loss = cfg.lambda_color * l_c + cfg.lambda_mask * l_m;
    opt.zero_grad();
    loss.backward();
    opt.step(it);
    bar.update(it + 1, {{"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}});
    if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < cfg.joint_iterations)
      ctx.checkpoints->save("stage3_joint", it + 1, opt);
  }
  bar.finish();
  detach_all(groups);
  ctx.checkpoints->save_finished("stage3_joint", named_tensors(groups));
}

}  // namespace

avatar::LayeredAvatar fit_layers(const StageContext& ctx, const Stage3Config& cfg,
                                 const LiftedLabels& lifted) {
  const auto& surface = ctx.posed.surface;
  std::vector<LayerState> layers;
  for (int label = kSkin; label < kNumLabels; ++label) {
    const auto faces = (lifted.face_labels == label).nonzero().view(-1);
    if (faces.numel() == 0) continue;
    layers.push_back({label, seed_layer(lifted, surface, faces,
                                        is_garment(label) ? cfg.copies_garment : cfg.copies_skin)});
  }
  // Layers in ascending label order; those not fitted yet are stood in for by their stage-1
  // Gaussians.
  for (std::size_t i = 0; i < layers.size(); ++i) {
    std::vector<const model::AnchoredGaussians*> others;
    std::vector<model::AnchoredGaussians> stand_ins;
    stand_ins.reserve(layers.size());
    for (std::size_t j = 0; j < layers.size(); ++j) {
      if (j == i) continue;
      if (j < i) {
        others.push_back(&layers[j].g);
      } else {
        stand_ins.push_back(
            select(lifted.gaussians, (lifted.face_labels == layers[j].label).nonzero().view(-1)));
        others.push_back(&stand_ins.back());
      }
    }
    fit_one_layer(ctx, cfg, layers[i], others);
  }
  refine_jointly(ctx, cfg, layers);

  avatar::LayeredAvatar out;
  for (int label : default_layer_order()) {
    for (auto& l : layers) {
      if (l.label == label) out.layers.push_back({label_name(label), label, std::move(l.g)});
    }
  }
  avatar::restack(out, surface);
  return out;
}

}  // namespace dama::recon

// Stage 3: per-layer geometry and appearance under masked RGB, then a joint refinement of the
// garment positions on the full composite.
#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/rotation.h"
#include "dama/losses/anchored_losses.h"
#include "dama/losses/regularisers.h"
#include "dama/recon/body_refinement.h"
#include "dama/recon/stage_common.h"
#include "dama/recon/stages.h"
#include "dama/recon/visual_hull.h"

namespace dama::recon {
namespace {

model::AnchoredGaussians concat(const model::AnchoredGaussians& a,
                                const model::AnchoredGaussians& b) {
  model::AnchoredGaussians out = a;
  auto cat = [](const at::Tensor& x, const at::Tensor& y) {
    return x.defined() && y.defined() ? at::cat({x.detach(), y.detach()}) : at::Tensor();
  };
  out.face_id = cat(a.face_id, b.face_id);
  out.bary_logits = cat(a.bary_logits, b.bary_logits);
  out.offset_raw = cat(a.offset_raw, b.offset_raw);
  out.offset_base = cat(a.offset_base, b.offset_base);
  out.local_xyz = cat(a.local_xyz, b.local_xyz);
  out.rot_rel = cat(a.rot_rel, b.rot_rel);
  out.log_scale = cat(a.log_scale, b.log_scale);
  out.opacity_logit = cat(a.opacity_logit, b.opacity_logit);
  out.features = cat(a.features, b.features);
  return out;
}

// `copies` Gaussians per face of `faces`, started from the stage-1 Gaussian of each face at
// distinct barycentric positions (scales shrunk so the copies tile the face), grey colour.
model::AnchoredGaussians seed_layer(const LiftedLabels& lifted, const model::AnchorSurface& surface,
                                    const at::Tensor& faces, int copies) {
  auto g = model::select_gaussians(lifted.gaussians, faces.repeat_interleave(copies));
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

// The skin under the other layers: one body surfel on each of `faces`, lying on the body at its
// smallest offset, in the mean parameterisation of `like`. Colours are set after the skin fit.
model::AnchoredGaussians seed_skin_under(const StageContext& ctx, const at::Tensor& faces,
                                         model::MeanParam mean_param) {
  model::InitOptions init;
  init.mean_param = mean_param;
  init.feature_value = 0.5f;
  return model::init_on_faces(faces, ctx.posed.surface, ctx.posed.face_half_extents, init);
}

// Mean training colour of each label's pixels: (kNumLabels,3), grey where a label is unseen.
at::Tensor label_mean_colors(const TrainingData& data) {
  auto sum = at::zeros({kNumLabels, 3}, at::kDouble);
  auto count = at::zeros({kNumLabels}, at::kDouble);
  for (const auto& v : data.train) {
    const auto m = v.mask.view({-1});
    sum.index_add_(0, m, v.rgb.reshape({-1, 3}).to(at::kDouble));
    count.index_add_(0, m, at::ones({m.numel()}, at::kDouble));
  }
  const auto mean = sum / count.clamp_min(1).unsqueeze(1);
  return at::where((count > 0).unsqueeze(1), mean, at::full_like(mean, 0.5)).to(at::kFloat);
}

// Colours of the unseen skin: the mean of the 8 nearest fitted skin Gaussians (by posed face
// centre); the label's mean training colour when no skin was fitted.
void fill_skin_colors(const StageContext& ctx, const model::AnchoredGaussians& seen,
                      model::AnchoredGaussians& under, const at::Tensor& mean_skin) {
  at::NoGradGuard no_grad;
  const auto& centres = ctx.posed.surface.face_centres;
  if (seen.size() == 0) {
    under.features = mean_skin.view({1, 3}).expand({under.size(), 3}).clone();
    return;
  }
  const geometry::PointIndex index(centres.index_select(0, seen.face_id));
  const int k = static_cast<int>(std::min<std::int64_t>(8, seen.size()));
  const auto nearest = index.knn(centres.index_select(0, under.face_id), k).first;  // (M,k)
  under.features =
      seen.features.detach().index_select(0, nearest.view(-1)).view({under.size(), k, 3}).mean(1);
}

// Starts the garment and hair layers at the visual hull of the training masks along their
// anchor normals (one ray per face, from its centroid).
void start_at_hull(const StageContext& ctx, const Stage3Config& cfg,
                   std::vector<model::AnchoredGaussians*> layers) {
  const auto& s = ctx.posed.surface;
  std::vector<at::Tensor> face_lists;
  for (const auto* g : layers) face_lists.push_back(std::get<0>(at::_unique(g->face_id)));
  if (face_lists.empty()) return;
  const auto faces = std::get<0>(at::_unique(at::cat(face_lists)));
  model::AnchoredGaussians centroids;
  centroids.face_id = faces;
  centroids.bary_logits = at::zeros({faces.size(0), 3});
  const auto origins = model::surface_points(centroids, s);
  const auto normals = model::interpolated_normals(centroids, s);
  const geometry::MeshDistance body(s.vertices, s.faces);
  HullRayOptions ho;
  ho.max_height = cfg.hull_max_height;
  const auto h = hull_heights(ctx.data->train, origins, normals, body, ho) * cfg.hull_fraction;
  auto per_face = at::zeros({s.faces.size(0)});
  per_face.index_put_({faces}, h);
  log_info("stage 3: visual-hull start heights, median ", h.median().item<double>() * 1000,
           " mm over ", faces.size(0), " faces");
  for (auto* g : layers) model::set_offsets(*g, s, per_face.index_select(0, g->face_id));
}

// The garments' thin scale raised to `thin_scale_min_pixels` at the body's centre.
Stage3Config with_visible_thin_scale(const StageContext& ctx, Stage3Config cfg) {
  if (cfg.thin_scale_min_pixels <= 0) return cfg;
  const auto c = ctx.posed.surface.vertices.mean(0).to(at::kDouble);  // (3)
  const geometry::Vec3 centre{c[0].item<double>(), c[1].item<double>(), c[2].item<double>()};
  const double visible = cfg.thin_scale_min_pixels * pixel_footprint(ctx.data->train, centre);
  if (visible > cfg.thin_scale) {
    log_info("stage 3: garment thin scale ", cfg.thin_scale * 1000, " → ", visible * 1000, " mm (",
             cfg.thin_scale_min_pixels, " px at the body)");
    cfg.thin_scale = visible;
  }
  return cfg;
}

struct LayerState {
  int label;
  model::AnchoredGaussians g;
};

// Garments: thin surfels of the configured size; skin and hair: round ones.
at::Tensor scale_loss(const Stage3Config& cfg, const LayerState& layer) {
  const auto& log_scale = layer.g.log_scale;
  if (is_garment(layer.label)) {
    return cfg.lambda_thin * (cfg.thin_scale_cap ? losses::thin_scale_cap(log_scale, cfg.thin_scale)
                                                 : losses::thin_scale(log_scale, cfg.thin_scale));
  }
  return cfg.lambda_aniso * losses::anisotropy_loss(at::exp(log_scale), 1.0);
}

// On ctx.loop.device: `layer` is there, the others are copied there.
void fit_layer_on_device(const StageContext& ctx, const Stage3Config& cfg, LayerState& layer,
                         const std::vector<const model::AnchoredGaussians*>& others) {
  auto& g = layer.g;
  const at::Device device = ctx.loop.device;
  const auto& surface = ctx.loop.posed;
  const std::string stage = "stage3_" + label_name(layer.label);
  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups = position_groups(g, pos_lr, "", cfg.decay_position);
  groups.push_back({"rot_rel", &g.rot_rel, cfg.lr_rotation});
  groups.push_back({"log_scale", &g.log_scale, cfg.lr_scale});
  groups.push_back({"color", &g.features, cfg.lr_color});
  if (cfg.optimise_opacity) groups.push_back({"opacity", &g.opacity_logit, cfg.lr_opacity});
  if (ctx.checkpoints->restore_finished(stage, named_tensors(groups))) return;

  std::vector<model::GaussianGeometry> other_geometry;
  std::int64_t other_count = 0;
  for (const auto* o : others) {
    other_geometry.push_back(model::to_world(model::to_device(*o, device), surface));
    other_count += o->size();
  }
  const bool priors = layer.label != kHair || cfg.hair_priors;
  const auto canonical_centres = ctx.loop.canonical.face_centres.index_select(0, g.face_id);
  StageOptimizer opt(groups, cfg.iterations_per_layer);
  const int start = ctx.checkpoints->restore(stage, opt);
  const LoopDraws draws =
      draw_iterations(ctx, 300 + layer.label, start, cfg.iterations_per_layer, 3);
  ProgressBar bar("stage 3: layer " + label_name(layer.label), cfg.iterations_per_layer);
  for (int it = start; it < cfg.iterations_per_layer; ++it) {
    const View& view = draws.view(it);
    const auto bg = draws.values_at(it);
    std::vector<model::GaussianGeometry> parts = {model::to_world(g, surface)};
    parts.insert(parts.end(), other_geometry.begin(), other_geometry.end());
    const auto own = at::cat({g.features, at::ones({g.size(), 1}, bg.options())}, 1);
    const auto bg_hidden = at::cat({bg, at::zeros({1}, bg.options())});
    const auto hidden = bg_hidden.view({1, 4}).expand({other_count, 4});
    render::RasterSettings rs;
    rs.background = bg_hidden;
    const auto r = render::rasterize(make_splats(parts, {own, hidden}), view.camera, rs);
    const auto in_layer = (covered_labels(view) == layer.label).unsqueeze(2);
    const auto target_rgb =
        at::where(in_layer, on_background(view, bg), bg.view({1, 1, 3}).expand_as(view.rgb));
    const auto l_c = (r.features.slice(2, 0, 3) - target_rgb).abs().mean();
    const auto l_m = (r.features.slice(2, 3, 4) - in_layer * coverage(view)).abs().mean();
    const auto l_s = scale_loss(cfg, layer);
    auto loss = cfg.lambda_color * l_c + cfg.lambda_mask * l_m + l_s +
                cfg.lambda_normal * depth_normal_loss(r, view.camera);
    if (priors) {
      const auto anchor = cfg.distance_on_surface ? model::surface_points(g, ctx.loop.canonical)
                                                  : model::means(g, ctx.loop.canonical);
      loss = loss + cfg.lambda_distance * losses::canonical_distance(anchor, canonical_centres) +
             cfg.lambda_rotation * losses::rotation_prior(g.rot_rel);
    }
    opt.zero_grad();
    loss.backward();
    opt.step(it);
    bar.update(it + 1, [&]() -> ProgressBar::Values {
      return {
          {"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}, {"L_m", l_m.item<double>()}};
    });
    if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < cfg.iterations_per_layer)
      ctx.checkpoints->save(stage, it + 1, opt);
  }
  bar.finish();
  detach_to_cpu(groups);
  ctx.checkpoints->save_finished(stage, named_tensors(groups));
}

void fit_one_layer(const StageContext& ctx, const Stage3Config& cfg, LayerState& layer,
                   const std::vector<const model::AnchoredGaussians*>& others) {
  layer.g = model::to_device(layer.g, ctx.loop.device);
  fit_layer_on_device(ctx, cfg, layer, others);
  layer.g = model::to_device(layer.g, at::kCPU);
}

// The body of the joint step: pose offsets from ctx.body (on the loops' device, beside the
// other parameters) and the surface they pose (on the CPU, where the rig is).
struct JointBody {
  explicit JointBody(at::Device device)
      : deltas{at::zeros({kRefinedJoints, 3}, at::device(device)),
               at::zeros({3}, at::device(device)), at::Tensor()} {}
  BodyDeltas deltas;
  BodyDeltas on_cpu() const { return {deltas.rotations.cpu(), deltas.translation.cpu(), {}}; }
  model::AnchorSurface surface(const StageContext& ctx) const {
    const auto v = offset_body_vertices(ctx.rig->fine, *ctx.body, on_cpu());
    return model::surface_from_vertices(*ctx.rig, v, v.slice(0, 0, ctx.rig->coarse.num_vertices()))
        .surface;
  }
  at::Tensor prior(const Stage3Config& cfg) const {
    return body_prior(
        deltas, {cfg.joint_body_lambda_pose, 8.0, cfg.joint_body_lambda_translation, 0.05, 0.0});
  }
};

// On ctx.loop.device: `layers` are there, `fixed` is copied there.
std::optional<BodyDeltas> refine_jointly_on_device(const StageContext& ctx, const Stage3Config& cfg,
                                                   std::vector<LayerState>& layers,
                                                   const std::vector<LayerState>& fixed) {
  const at::Device device = ctx.loop.device;
  const double pos_lr = cfg.lr_position * ctx.data->rig_radius;
  std::vector<ParamGroup> groups;
  for (auto& l : layers) {
    if (!is_garment(l.label)) continue;
    const std::string prefix = label_name(l.label) + "_";
    auto p = position_groups(l.g, pos_lr, prefix, cfg.decay_position);
    groups.insert(groups.end(), p.begin(), p.end());
    if (cfg.joint_rotations) groups.push_back({prefix + "rot_rel", &l.g.rot_rel, cfg.lr_rotation});
  }
  if (groups.empty()) return std::nullopt;
  const bool move_body = cfg.joint_body && ctx.body != nullptr;
  JointBody body(device);
  if (move_body) {
    // Decayed, so that the body settles before the garments' last steps.
    groups.push_back({"body_rotations", &body.deltas.rotations, cfg.joint_body_lr_pose, true});
    groups.push_back(
        {"body_translation", &body.deltas.translation, cfg.joint_body_lr_translation, true});
  }
  if (cfg.joint_colors) {
    for (auto& l : layers)
      groups.push_back({label_name(l.label) + "_color", &l.g.features, cfg.lr_color, true});
  }
  if (cfg.joint_scales) {
    for (auto& l : layers) {
      const std::string prefix = label_name(l.label) + "_";
      groups.push_back({prefix + "log_scale", &l.g.log_scale, cfg.lr_scale});
      if (cfg.optimise_opacity)
        groups.push_back({prefix + "opacity", &l.g.opacity_logit, cfg.lr_opacity});
    }
  }
  const auto result = [&]() -> std::optional<BodyDeltas> {
    if (!move_body) return std::nullopt;
    return body.on_cpu();
  };
  if (ctx.checkpoints->restore_finished("stage3_joint", named_tensors(groups))) return result();
  StageOptimizer opt(groups, cfg.joint_iterations);
  const int start = ctx.checkpoints->restore("stage3_joint", opt);
  constexpr int kClasses = kNumLabels - 1;
  std::vector<LayerState> fixed_here;
  fixed_here.reserve(fixed.size());
  for (const auto& l : fixed) fixed_here.push_back({l.label, model::to_device(l.g, device)});
  std::vector<const LayerState*> drawn;
  for (const auto& l : layers) drawn.push_back(&l);
  for (const auto& l : fixed_here) drawn.push_back(&l);
  std::vector<at::Tensor> onehots;
  for (const auto* l : drawn) {
    const auto label = at::full({l->g.size()}, l->label - 1, at::dtype(at::kLong).device(device));
    onehots.push_back(at::one_hot(label, kClasses).to(at::kFloat));
  }
  const LoopDraws draws = draw_iterations(ctx, 399, start, cfg.joint_iterations, 3);
  ProgressBar bar("stage 3: joint refinement", cfg.joint_iterations);
  for (int it = start; it < cfg.joint_iterations; ++it) {
    const View& view = draws.view(it);
    const auto bg = draws.values_at(it);
    std::vector<model::GaussianGeometry> parts;
    std::vector<at::Tensor> features;
    // The body is posed on the CPU (its rig is there), its surface moved here with its graph.
    const model::AnchorSurface posed =
        move_body ? model::to_device(body.surface(ctx), device) : ctx.loop.posed;
    for (std::size_t i = 0; i < drawn.size(); ++i) {
      parts.push_back(model::to_world(drawn[i]->g, posed));
      features.push_back(at::cat({drawn[i]->g.features, onehots[i]}, 1));
    }
    render::RasterSettings rs;
    rs.background = at::cat({bg, at::zeros({kClasses}, bg.options())});
    const auto r = render::rasterize(make_splats(parts, features), view.camera, rs);
    const auto l_c = (r.features.slice(2, 0, 3) - on_background(view, bg)).abs().mean();
    const auto target_labels = label_indicators(covered_labels(view)) * coverage(view);
    const auto l_m = (r.features.slice(2, 3) - target_labels).abs().mean();
    auto loss = cfg.lambda_color * l_c + cfg.lambda_mask * l_m;
    if (cfg.joint_scales) {
      for (const auto& l : layers) loss = loss + scale_loss(cfg, l);
    }
    if (move_body) loss = loss + body.prior(cfg);
    opt.zero_grad();
    loss.backward();
    opt.step(it);
    bar.update(it + 1, [&]() -> ProgressBar::Values {
      return {{"loss", loss.item<double>()}, {"L_c", l_c.item<double>()}};
    });
    if ((it + 1) % ctx.checkpoint_every == 0 && it + 1 < cfg.joint_iterations)
      ctx.checkpoints->save("stage3_joint", it + 1, opt);
  }
  bar.finish();
  detach_to_cpu(groups);
  ctx.checkpoints->save_finished("stage3_joint", named_tensors(groups));
  return result();
}

// `fixed`: drawn in the composite with their colours, not optimised (the skin under garments).
// With cfg.joint_body the body's pose moves too; returns its offsets from ctx.body (else none).
std::optional<BodyDeltas> refine_jointly(const StageContext& ctx, const Stage3Config& cfg,
                                         std::vector<LayerState>& layers,
                                         const std::vector<LayerState>& fixed) {
  if (cfg.joint_iterations <= 0) return std::nullopt;
  for (auto& l : layers) l.g = model::to_device(l.g, ctx.loop.device);
  std::optional<BodyDeltas> moved = refine_jointly_on_device(ctx, cfg, layers, fixed);
  for (auto& l : layers) l.g = model::to_device(l.g, at::kCPU);
  return moved;
}

// Stacking bases of the seeded layers as the finished avatar will have them (the skin under
// the garments is the lowest layer), so that the start heights are measured from them.
void stack_seeds(const model::AnchorSurface& surface, std::vector<LayerState>& layers,
                 std::vector<LayerState>& under) {
  avatar::LayeredAvatar a;
  for (int label : default_layer_order()) {
    for (auto* group : {&under, &layers}) {
      for (auto& l : *group) {
        if (l.label == label) a.layers.push_back({"", label, l.g});
      }
    }
  }
  avatar::restack(a, surface);
  std::size_t i = 0;
  for (int label : default_layer_order()) {
    for (auto* group : {&under, &layers}) {
      for (auto& l : *group) {
        if (l.label == label) l.g.offset_base = a.layers[i++].gaussians.offset_base;
      }
    }
  }
}

}  // namespace

avatar::LayeredAvatar fit_layers(const StageContext& ctx, const Stage3Config& config,
                                 const LiftedLabels& lifted, body::BodyParams* refined_body) {
  const auto& surface = ctx.posed.surface;
  const Stage3Config cfg = with_visible_thin_scale(ctx, config);
  const at::Tensor mean_colors = label_mean_colors(*ctx.data);
  std::vector<LayerState> layers;
  for (int label = kSkin; label < kNumLabels; ++label) {
    const auto faces = (lifted.face_labels == label).nonzero().view(-1);
    if (faces.numel() == 0) continue;
    layers.push_back({label, seed_layer(lifted, surface, faces,
                                        is_garment(label) ? cfg.copies_garment : cfg.copies_skin)});
    auto& g = layers.back().g;
    const auto o = static_cast<float>(std::clamp(cfg.initial_opacity, 1e-3, 1 - 1e-6));
    g.opacity_logit = at::full({g.size()}, std::log(o / (1 - o)));
    if (cfg.init_color_from_images)
      g.features = mean_colors[label].view({1, 3}).expand({g.size(), 3}).clone();
  }
  std::vector<LayerState> under;  // at most one: the skin under every other layer
  if (cfg.skin_under_garments) {
    const auto faces = (lifted.face_labels != kSkin).nonzero().view(-1);
    if (faces.numel() > 0)
      under.push_back({kSkin, seed_skin_under(ctx, faces, lifted.gaussians.mean_param)});
  }
  stack_seeds(surface, layers, under);
  if (cfg.init_offsets_from_hull) {
    std::vector<model::AnchoredGaussians*> lifted_layers;
    for (auto& l : layers) {
      if (l.label != kSkin || cfg.skin_from_hull) lifted_layers.push_back(&l.g);
    }
    start_at_hull(ctx, cfg, lifted_layers);
  }
  // Layers in ascending label order, the others drawn as occluders where they start or ended.
  bool skin_fitted = false;
  for (std::size_t i = 0; i < layers.size(); ++i) {
    std::vector<const model::AnchoredGaussians*> others;
    for (std::size_t j = 0; j < layers.size(); ++j) {
      if (j != i) others.push_back(&layers[j].g);
    }
    for (const auto& u : under) others.push_back(&u.g);
    fit_one_layer(ctx, cfg, layers[i], others);
    if (layers[i].label == kSkin) {
      for (auto& u : under) fill_skin_colors(ctx, layers[i].g, u.g, mean_colors[kSkin]);
      skin_fitted = true;
    }
  }
  if (!skin_fitted) {
    for (auto& u : under)
      fill_skin_colors(ctx, model::AnchoredGaussians{}, u.g, mean_colors[kSkin]);
  }
  const std::optional<BodyDeltas> moved = refine_jointly(ctx, cfg, layers, under);
  model::PosedRig final_body = ctx.posed;
  if (moved && ctx.body) {
    const body::BodyParams params = apply(*ctx.body, *moved);
    final_body = model::pose_rig(*ctx.rig, params);
    if (refined_body) *refined_body = params;
    log_info("stage 3: joint refinement moved the body by ",
             moved->translation.norm().item<double>() * 1000, " mm and up to ",
             moved->rotations.norm(2, 1).max().item<double>() * 180 / M_PI, "° at a joint");
  } else if (refined_body && ctx.body) {
    *refined_body = *ctx.body;
  }

  avatar::LayeredAvatar out;
  for (int label : default_layer_order()) {
    for (auto& l : layers) {
      if (l.label != label) continue;
      if (label == kSkin && !under.empty()) l.g = concat(l.g, under.front().g);
      out.layers.push_back({label_name(label), label, std::move(l.g)});
    }
    if (label == kSkin && !under.empty() && out.find("skin") < 0)
      out.layers.push_back({"skin", kSkin, std::move(under.front().g)});
  }
  avatar::restack(out, final_body.surface);
  const std::int64_t lowered = avatar::keep_clear_of_the_body(out, final_body);
  if (lowered > 0)
    log_info("stage 3: lowered ", lowered, " Gaussians that reached into another body part");
  const std::int64_t dropped = avatar::drop_gaussians_inside_the_body(out, final_body);
  if (dropped > 0)
    log_warn("stage 3: removed ", dropped,
             " Gaussians anchored inside the body, where the fitted body folds into itself (no "
             "offset lifts them out; check the fit there)");
  return out;
}

}  // namespace dama::recon

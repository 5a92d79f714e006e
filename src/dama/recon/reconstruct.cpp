#include "dama/recon/reconstruct.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <tuple>

#include "dama/avatar/avatar_render.h"
#include "dama/body/body_params.h"
#include "dama/core/atomic_write.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/output_lock.h"
#include "dama/eval/metrics.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"
#include "dama/recon/body_refinement.h"
#include "dama/recon/stages.h"
#include "dama/render/rasterize.h"

namespace fs = std::filesystem;

namespace dama::recon {
namespace {

Json json_number_or_null(double x) {
  return std::isnan(x) ? Json() : Json(x);
}

class StageTimer {
 public:
  explicit StageTimer(double& seconds)
      : seconds_(seconds), start_(std::chrono::steady_clock::now()) {}
  ~StageTimer() {
    seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  double& seconds_;
  std::chrono::steady_clock::time_point start_;
};

avatar::BodyReference body_reference(const io::Dataset& dataset, const ReconstructOptions& o) {
  avatar::BodyReference ref;
  ref.model = dataset.body.model;
  ref.model_path = o.body_model_path.empty() ? dataset.body.model_path : o.body_model_path;
  ref.subdivide = o.config.subdivide;
  ref.builtin_faces = o.config.builtin_faces;
  ref.params = body::read_body_params(dataset.body_params_path());
  ref.params.validate(dataset.body_params_path().string());
  ref.gender = ref.params.gender;
  return ref;
}

// Refusals that need no input read: an existing avatar or interrupted run without --resume, an
// unknown method, and an --out that is the dataset itself or inside it.
void check_output(const ReconstructOptions& o) {
  const auto absolute = [](const fs::path& p) {
    const fs::path a = fs::weakly_canonical(p);
    return a.filename().empty() ? a.parent_path() : a;  // "D/" as "D"
  };
  const fs::path data = absolute(o.data), out = absolute(o.out);
  const auto [d, _] = std::mismatch(data.begin(), data.end(), out.begin(), out.end());
  require(d != data.end(), o.out.string(),
          "--out is the dataset folder or inside it; choose a folder outside " + o.data.string());
  validate_config(o.config, "configuration");
  const fs::path marker = o.out / "avatar.json";
  require(
      o.resume || !fs::exists(marker), marker.string(),
      "an avatar already exists here; pass --resume to continue its run or choose another --out");
  const fs::path cfg = o.out / "config.json";
  require(o.resume || !fs::exists(cfg), cfg.string(),
          "an interrupted run is here; pass --resume to continue it or choose another --out");
}

// Called once every input has been read and checked, so a refused run writes nothing.
void prepare_output(const ReconstructOptions& o) {
  const fs::path cfg = o.out / "config.json";
  const Json current = config_to_json(o.config);
  if (o.resume && fs::exists(cfg)) {
    require(read_json(cfg) == current, cfg.string(),
            "--resume with a different configuration than the interrupted run");
  }
  write_json(cfg, current);
}

void write_outputs(const avatar::LayeredAvatar& avatar, const StageContext& ctx,
                   const fs::path& out) {
  avatar::save_avatar(out, avatar);
  avatar::export_splats(avatar, ctx.posed.surface, out / "export" / "posed");
  avatar::export_splats(avatar, ctx.canonical.surface, out / "export" / "canonical");
  for (std::size_t v = 0; v < ctx.data->test.size(); ++v) {
    const auto& cam = ctx.data->test[v].camera;
    const auto render = [&](const std::vector<int>& layers) {  // on the loops' device
      return avatar::render_avatar(avatar, ctx.posed.surface, cam, layers, {1.f, 1.f, 1.f},
                                   ctx.loop.device)
          .rgb;
    };
    io::write_png(out / "renders" / (cam.name + "_full.png"), render({}));
    for (int l = 0; l < static_cast<int>(avatar.layers.size()); ++l) {
      io::write_png(out / "renders" / (cam.name + "_" + avatar.layers[l].name + ".png"),
                    render({l}));
    }
  }
}

// Training-view mIoU of the lifted face labels: each face's label drawn by its stage-1 Gaussian,
// argmax where the coverage exceeds 0.5, against the training masks; over every pixel, and over
// the pixels that are foreground in both (label agreement where the body is seen, free of the
// silhouette gap between loose garments and the body-tight stage-1 Gaussians).
std::pair<double, double> train_view_label_miou(const StageContext& ctx,
                                                const LiftedLabels& lifted) {
  at::NoGradGuard no_grad;
  // Rendered on the loops' device, counted on the CPU.
  const at::Device device = ctx.loop.device;
  const auto geometry = model::to_world(model::to_device(lifted.gaussians, device), ctx.loop.posed);
  const auto features = at::one_hot(lifted.face_labels - 1, kNumLabels - 1).to(device, at::kFloat);
  eval::Confusion all(kNumLabels), on_body(kNumLabels);
  for (const auto& view : ctx.data->train) {
    const auto r = render::rasterize(
        {geometry.means, geometry.quats, geometry.scales, geometry.opacities, features},
        view.camera);
    const auto pred = at::where(r.alpha.squeeze(2) > 0.5, r.features.argmax(2) + 1,
                                at::zeros({}, r.features.options().dtype(at::kLong)))
                          .cpu();
    all.add(pred, view.mask);
    const auto both = (pred > 0) & (view.mask > 0);
    on_body.add(pred.masked_select(both).view({1, -1}),
                view.mask.masked_select(both).view({1, -1}));
  }
  const std::vector<double> iou = all.iou_per_class();
  for (int l = 0; l < kNumLabels; ++l)
    log_verbose("stage 1: training-view IoU of ", label_name(l), " ", iou[l]);
  return {all.miou(), on_body.miou()};
}

// Stages 1–3 of DAMA, with the label-lifting diagnostics in `summary`.
avatar::LayeredAvatar run_stages(const StageContext& ctx, const ReconstructOptions& o,
                                 ReconstructSummary& summary, avatar::FaceLabels& face_labels,
                                 body::BodyParams* refined_body) {
  LiftedLabels lifted;
  {
    StageTimer t(summary.stage_seconds["stage1"]);
    lifted = lift_labels(ctx, o.config.stage1, o.config.mean_param);
  }
  std::tie(summary.stage1_train_view_miou, summary.stage1_train_view_miou_on_body) =
      train_view_label_miou(ctx, lifted);
  log_info("stage 1: label mIoU on the training views ", summary.stage1_train_view_miou, " (",
           summary.stage1_train_view_miou_on_body, " where both are foreground)");
  face_labels.stage1 = lifted.face_labels.clone();
  {
    StageTimer t(summary.stage_seconds["stage2"]);
    summary.stage2_relabelled_faces = refine_face_labels(ctx, o.config.stage2, lifted);
  }
  face_labels.stage2 = lifted.face_labels.clone();
  StageTimer t(summary.stage_seconds["stage3"]);
  return fit_layers(ctx, o.config.stage3, lifted, refined_body);
}

// Replaces the given fit by its refinement (kept as ref.given_params).
void refine_body_fit(const TrainingData& data, const model::BodyRig& rig, const ReconConfig& config,
                     const Checkpointer& checkpoints, at::Device device, avatar::BodyReference& ref,
                     ReconstructSummary& summary) {
  StageTimer t(summary.stage_seconds["body_fit"]);
  const BodyRefinement fit =
      refine_body(data.train, rig.coarse, ref.params, config.stage1, &checkpoints,
                  std::max(1, config.checkpoint_every), device);
  log_info("stage 1: body fit, vertices outside the silhouettes by ", fit.silhouette_given_px,
           " px → ", fit.silhouette_refined_px, " px (at 256²), objective ", fit.loss_given, " → ",
           fit.loss_refined, ", self-intersections ", fit.self_intersections_given, " → ",
           fit.self_intersections_refined, fit.kept_given ? " (the given fit kept)" : "");
  summary.body_outside_given_px = fit.silhouette_given_px;
  summary.body_outside_refined_px = fit.silhouette_refined_px;
  summary.body_objective_given = fit.loss_given;
  summary.body_objective_refined = fit.loss_refined;
  summary.body_fit_kept_given = fit.kept_given;
  ref.given_params = ref.params;
  ref.params = fit.params;
}

}  // namespace

ReconstructSummary reconstruct(const ReconstructOptions& o) {
  ReconstructSummary summary;
  const at::Device device = render::select_device(o.device);
  check_output(o);
  const OutputLock lock(o.out);
  const io::Dataset dataset = io::read_dataset(o.data);
  const TrainingData data = load_training_data(dataset, o.config.resolution);
  require(std::any_of(
              data.train.begin(), data.train.end(),
              [](const View& v) { return v.mask.defined() && (v.mask > 0).any().item<bool>(); }),
          (o.data / "masks").string(),
          "every training mask is background: there is no subject to reconstruct");
  avatar::BodyReference ref = body_reference(dataset, o);
  const model::BodyRig rig = avatar::make_rig(ref, (o.data / "scene.json").string());
  prepare_output(o);
  if (o.resume) remove_stale_temporaries_in(o.out);  // files a killed run was writing
  const Checkpointer checkpoints(o.out / "checkpoints", o.resume);
  if (o.config.method == "dama" && o.config.stage1.refine_body)
    refine_body_fit(data, rig, o.config, checkpoints, device, ref, summary);
  StageContext ctx;
  ctx.data = &data;
  ctx.rig = &rig;
  ctx.body = &ref.params;
  ctx.posed = model::pose_rig(rig, ref.params);
  ctx.canonical = model::pose_rig(rig, body::canonical_params(ref.params));
  ctx.seed = o.config.seed;
  ctx.checkpoints = &checkpoints;
  ctx.checkpoint_every = std::max(1, o.config.checkpoint_every);
  place_loops_on(ctx, device);
  log_info("reconstruct: ", data.train.size(), " training / ", data.test.size(), " test views at ",
           data.train.front().camera.width, "x", data.train.front().camera.height, ", ",
           rig.fine.num_faces(), " anchor faces, preset ", o.config.preset,
           ", mean parameterisation ", o.config.mean_param, ", on ", device.str());

  avatar::LayeredAvatar avatar;
  if (o.config.method == "2dgs") {
    StageTimer t(summary.stage_seconds["baseline_2dgs"]);
    const auto& s3 = o.config.stage3;
    avatar = fit_plain_2dgs(ctx, s3, 4 * s3.iterations_per_layer + s3.joint_iterations);
  } else {
    avatar::FaceLabels face_labels;
    body::BodyParams body = ref.params;
    avatar = run_stages(ctx, o, summary, face_labels, &body);
    avatar.face_labels = face_labels;
    if (o.config.stage3.joint_body) {  // the avatar stands on the body stage 3 left
      if (!ref.given_params) ref.given_params = ref.params;
      ref.params = body;
      ctx.body = &ref.params;
      ctx.posed = model::pose_rig(rig, ref.params);
    }
  }
  avatar.body = ref;
  avatar.config = config_to_json(o.config);
  summary.gaussians = avatar.num_gaussians();
  {
    StageTimer t(summary.stage_seconds["outputs"]);
    write_outputs(avatar, ctx, o.out);
  }
  Json j = {{"stage_seconds", summary.stage_seconds},
            {"method", o.config.method},
            {"stage1_train_view_miou", json_number_or_null(summary.stage1_train_view_miou)},
            {"stage1_train_view_miou_on_body",
             json_number_or_null(summary.stage1_train_view_miou_on_body)},
            {"stage2_relabelled_faces", summary.stage2_relabelled_faces},
            {"body_outside_px",
             {{"given", json_number_or_null(summary.body_outside_given_px)},
              {"refined", json_number_or_null(summary.body_outside_refined_px)}}},
            {"body_objective",
             {{"given", json_number_or_null(summary.body_objective_given)},
              {"refined", json_number_or_null(summary.body_objective_refined)}}},
            {"body_fit_kept_given", summary.body_fit_kept_given},
            {"gaussians", summary.gaussians}};
  write_json(o.out / "summary.json", j);
  return summary;
}

}  // namespace dama::recon

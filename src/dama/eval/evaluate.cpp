#include "dama/eval/evaluate.h"

#include <ATen/ATen.h>
#include <torch/script.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include "dama/avatar/avatar_render.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/progress.h"
#include "dama/eval/layer_checks.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/mesh_io.h"
#include "dama/io/npz.h"
#include "dama/losses/image_losses.h"

namespace fs = std::filesystem;

namespace dama::eval {
namespace {

class Lpips {
 public:
  explicit Lpips(const std::string& path) {
    try {
      // On the CPU, where its inputs are, whatever device it was saved from.
      module_ = torch::jit::load(path, at::kCPU);
    } catch (const c10::Error& e) {
      throw Error(path, "cannot load the LPIPS TorchScript module: " +
                            std::string(e.what_without_backtrace()));
    }
    module_.eval();
  }
  // a, b: (H,W,3) in [0,1].
  double operator()(const at::Tensor& a, const at::Tensor& b) {
    auto nchw = [](const at::Tensor& x) {
      return (x.permute({2, 0, 1}).unsqueeze(0) * 2 - 1).contiguous();
    };
    torch::NoGradGuard no_grad;
    return module_.forward({nchw(a), nchw(b)}).toTensor().mean().item<double>();
  }

 private:
  torch::jit::script::Module module_;
};

// (N,3) points of gt/<prefix>_<name>.ply, or nullopt when the file is absent.
std::optional<at::Tensor> gt_points(const fs::path& data, const std::string& name,
                                    const std::string& prefix = "samples") {
  const fs::path path = data / "gt" / (prefix + "_" + name + ".ply");
  if (!fs::exists(path)) return std::nullopt;
  return io::read_ply_mesh(path).vertices;
}

// The offset errors of every layer whose true surface is in gt/, and of the garments together.
void add_offset_errors(const avatar::LayeredAvatar& avatar, const model::AnchorSurface& surface,
                       const fs::path& data, EvalResult& r) {
  std::map<int, std::shared_ptr<geometry::MeshDistance>> truth;
  std::vector<at::Tensor> heights, truths;
  std::int64_t garment_gaussians = 0;
  for (const auto& layer : avatar.layers) {
    const fs::path path = data / "gt" / (label_name(layer.label) + ".ply");
    if (!fs::exists(path)) continue;
    auto& t = truth[layer.label];
    if (!t) {
      const io::MeshData mesh = io::read_ply_mesh(path);
      t = std::make_shared<geometry::MeshDistance>(mesh.vertices, mesh.faces);
    }
    OffsetError e = offset_error(layer.gaussians, surface, *t);
    if (is_garment(layer.label)) {
      heights.push_back(e.heights_mm);
      truths.push_back(e.truth_mm);
      garment_gaussians += e.gaussians;
    }
    r.layers[layer.name].offset = std::move(e);
  }
  if (!heights.empty())
    r.garment_offset = summarise_offsets(at::cat(heights), at::cat(truths), garment_gaussians);
}

// Per-face label mIoU of the avatar's stage-1 and stage-2 labels against the true outermost
// label of each coarse body face (gt/face_labels.npy), through the anchor faces' parents.
void add_face_label_scores(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                           const fs::path& data, EvalResult& r) {
  const fs::path path = data / "gt" / "face_labels.npy";
  const auto& labels = avatar.face_labels;
  if (!fs::exists(path) || !labels.stage1.defined() || !labels.stage2.defined()) return;
  const at::Tensor coarse = io::read_npy(path).to(at::kLong);
  require(coarse.dim() == 1 && coarse.size(0) == rig.coarse.num_faces(), path.string(),
          "expected one label per body face (" + std::to_string(rig.coarse.num_faces()) + ")");
  const at::Tensor truth = coarse.index_select(0, rig.fine_to_coarse);
  auto score = [&](const at::Tensor& predicted) -> std::optional<double> {
    if (predicted.numel() != truth.numel()) return std::nullopt;
    Confusion c(kNumLabels);
    c.add(predicted.view({1, -1}).clamp(0, kNumLabels - 1), truth.view({1, -1}));
    return c.miou();
  };
  r.face_miou_stage1 = score(labels.stage1);
  r.face_miou_stage2 = score(labels.stage2);
}

void add_body_errors(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                     const fs::path& data, EvalResult& r) {
  const fs::path path = data / "gt" / "body.npz";
  if (!fs::exists(path)) return;
  const body::BodyParams truth = body::read_body_params_npz(path);
  truth.validate(path.string());
  const auto& body = avatar.body;
  r.body_given =
      body_error(rig.coarse, body.given_params ? *body.given_params : body.params, truth);
  if (body.given_params) r.body_refined = body_error(rig.coarse, body.params, truth);
}

constexpr double kHistogramRangeMm = 30;
constexpr int kHistogramBins = 60;

}  // namespace

std::vector<at::Tensor> chamfer_means(const avatar::LayeredAvatar& a,
                                      const model::AnchorSurface& s) {
  auto log_transmittance = at::zeros({s.faces.size(0)}, at::kDouble);
  for (const auto& l : a.layers) {
    if (l.label == kSkin || l.gaussians.size() == 0) continue;
    const auto alpha = at::sigmoid(l.gaussians.opacity_logit.to(at::kDouble));
    log_transmittance.index_add_(0, l.gaussians.face_id, at::log1p(-alpha).clamp_min(-100.0));
  }
  const auto covered = log_transmittance < std::log(0.5);
  std::vector<at::Tensor> out;
  for (const auto& l : a.layers) {
    const auto m = model::means(l.gaussians, s);
    out.push_back(
        l.label == kSkin
            ? m.index_select(0, (~covered.index_select(0, l.gaussians.face_id)).nonzero().view(-1))
            : m);
  }
  return out;
}

EvalResult evaluate(const avatar::LayeredAvatar& avatar, const fs::path& data,
                    const EvalOptions& o) {
  at::NoGradGuard no_grad;
  const at::Device device = render::select_device(o.device);
  const io::Dataset dataset = io::read_dataset(data);
  avatar::BodyReference body = avatar.body;
  if (!o.body_model_path.empty()) body.model_path = o.body_model_path;
  const model::BodyRig rig = avatar::make_rig(body, "avatar.json");
  avatar::check_anchors(avatar, rig, "avatar");
  const model::PosedRig posed = model::pose_rig(rig, avatar.body.params);
  EvalResult r;

  const std::vector<int> test = dataset.split_indices("test");
  require(!test.empty(), (data / "scene.json").string(),
          "the dataset has no test views to evaluate on");
  std::optional<Lpips> lpips;
  if (!o.lpips_model.empty()) lpips.emplace(o.lpips_model);
  Confusion confusion(kNumLabels);
  double psnr_sum = 0, ssim_sum = 0, lpips_sum = 0;
  ProgressBar bar("eval: test views", static_cast<long>(test.size()));
  for (std::size_t i = 0; i < test.size(); ++i) {
    const int v = test[i];
    const auto& cam = dataset.views[v].camera;
    const avatar::AvatarRender render =
        avatar::render_avatar(avatar, posed.surface, cam, {}, {1.f, 1.f, 1.f}, device);
    const at::Tensor truth = dataset.load_image(v);
    psnr_sum += psnr(render.rgb, truth);
    ssim_sum += losses::ssim(render.rgb, truth).item<double>();
    if (lpips) lpips_sum += (*lpips)(render.rgb, truth);
    if (!dataset.views[v].mask.empty()) {
      const at::Tensor mask = dataset.load_mask(v);
      confusion.add(render.labels, mask);
      if (!r.silhouette) r.silhouette.emplace();
      r.silhouette->add(render.rgb, truth, mask > 0);
      r.silhouette->add_coverage(render.alpha.squeeze(-1) > 0.5, mask, render.labels);
    }
    if (!o.renders_dir.empty()) {
      io::write_png(fs::path(o.renders_dir) / (cam.name + "_rgb.png"), render.rgb);
      io::write_label_png(fs::path(o.renders_dir) / (cam.name + "_labels.png"), render.labels);
    }
    bar.update(static_cast<long>(i + 1));
  }
  bar.finish();
  r.test_views = static_cast<int>(test.size());
  r.psnr = psnr_sum / r.test_views;
  r.ssim = ssim_sum / r.test_views;
  if (lpips) r.lpips = lpips_sum / r.test_views;
  r.miou = confusion.miou();
  r.macc = confusion.macc();
  r.mf1 = confusion.mf1();
  r.iou_per_class = confusion.iou_per_class();
  const at::Tensor truth_pixels = confusion.matrix().sum(1);
  for (int c = 0; c < kNumLabels; ++c) {
    r.truth_pixels_per_class.push_back(truth_pixels[c].item<int64_t>());
  }

  const std::vector<at::Tensor> seen_means = chamfer_means(avatar, posed.surface);
  if (const auto gt = gt_points(data, "full")) r.chamfer = chamfer(*gt, at::cat(seen_means));
  const at::Tensor means = avatar::avatar_splats(avatar, posed.surface).geometry.means;
  const at::Tensor coarse_faces = rig.coarse.faces();
  r.penetration_paper = penetration_paper(means, posed.coarse_vertices, coarse_faces);
  r.penetration_exact = penetration_exact(means, posed.coarse_vertices, coarse_faces);

  const std::vector<LayerOrderCheck> order = check_layer_order(avatar, posed.surface);
  for (std::size_t i = 0; i < avatar.layers.size(); ++i) {
    const auto& layer = avatar.layers[i];
    LayerMetrics& m = r.layers[layer.name];
    m.gaussians = layer.gaussians.size();
    m.order_violation_percent = order[i].height_violation_percent;
    if (seen_means[i].size(0) == 0) continue;
    const std::string name = label_name(layer.label);
    if (const auto gt = gt_points(data, name)) m.chamfer = chamfer(*gt, seen_means[i]);
    if (const auto gt = gt_points(data, name, "visible"); gt && gt->size(0) > 0)
      m.chamfer_visible = chamfer(*gt, seen_means[i]);
  }
  add_offset_errors(avatar, posed.surface, data, r);
  add_face_label_scores(avatar, rig, data, r);
  add_body_errors(avatar, rig, data, r);
  if (!o.offset_histogram_png.empty()) {
    std::vector<HistogramRow> rows;
    for (const auto& layer : avatar.layers) {
      const auto& m = r.layers[layer.name];
      if (!m.offset || m.offset->measured == 0) continue;
      rows.push_back({layer.name, label_color(layer.label),
                      histogram(m.offset->errors_mm, kHistogramRangeMm, kHistogramBins)});
    }
    if (!rows.empty()) write_histogram_png(o.offset_histogram_png, rows, 10);
  }
  return r;
}

namespace {

Json offset_json(const std::optional<OffsetError>& e) {
  if (!e) return Json();
  return {{"gaussians", e->gaussians},
          {"measured", e->measured},
          {"median_abs_mm", e->median_abs_mm},
          {"p90_abs_mm", e->p90_abs_mm},
          {"mean_signed_mm", e->mean_signed_mm},
          {"median_height_mm", e->median_height_mm},
          {"median_truth_mm", e->median_truth_mm},
          {"histogram",
           {{"range_mm", kHistogramRangeMm},
            {"counts", histogram(e->errors_mm, kHistogramRangeMm, kHistogramBins)}}}};
}

// {label: {"iou": IoU or null, "truth_pixels": n}} for labels 1..6.
Json labels_json(const EvalResult& r) {
  Json j = Json::object();
  for (std::size_t c = 1; c < r.iou_per_class.size(); ++c) {
    const double iou = r.iou_per_class[c];
    j[label_name(static_cast<int>(c))] = {{"iou", std::isnan(iou) ? Json() : Json(iou)},
                                          {"truth_pixels", r.truth_pixels_per_class[c]}};
  }
  return j;
}

Json chamfer_json(const std::optional<ChamferResult>& c) {
  if (!c) return Json();
  return {
      {"mean_mm", c->mean_mm}, {"gt_to_pred_mm", c->a_to_b_mm}, {"pred_to_gt_mm", c->b_to_a_mm}};
}

std::string fmt(double x, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, x);
  return buf;
}

}  // namespace

Json to_json(const EvalResult& r) {
  Json layers = Json::object();
  for (const auto& [name, m] : r.layers) {
    layers[name] = {{"gaussians", m.gaussians},
                    {"chamfer", chamfer_json(m.chamfer)},
                    {"chamfer_visible", chamfer_json(m.chamfer_visible)},
                    {"order_violation_percent", m.order_violation_percent},
                    {"offset_error", offset_json(m.offset)}};
  }
  auto body_json = [](const std::optional<BodyError>& e) {
    return e ? Json{{"joint_mm", e->joint_mm},
                    {"vertex_mm", e->vertex_mm},
                    {"worst_joint", e->worst_joint},
                    {"worst_joint_mm", e->worst_joint_mm}}
             : Json();
  };
  auto by_label = [&](double (SilhouetteError::*share)(int) const) {
    Json j = Json::object();
    for (int label = kSkin; label < kNumLabels; ++label)
      j[label_name(label)] = (*r.silhouette.*share)(label);
    return j;
  };
  return {
      {"test_views", r.test_views},
      {"body_error", {{"given", body_json(r.body_given)}, {"refined", body_json(r.body_refined)}}},
      {"psnr", r.psnr},
      {"ssim", r.ssim},
      {"silhouette_error",
       r.silhouette ? Json{{"band_px", r.silhouette->band_px()},
                           {"band_share_percent", 100 * r.silhouette->band_share()},
                           {"background_share_percent", 100 * r.silhouette->background_share()},
                           {"psnr_outside_band", r.silhouette->psnr_outside_band()},
                           {"covered_outside_percent", r.silhouette->covered_outside_percent()},
                           {"uncovered_inside_percent", r.silhouette->uncovered_inside_percent()},
                           {"covered_outside_by_rendered_label_percent",
                            by_label(&SilhouetteError::covered_outside_percent)},
                           {"uncovered_inside_by_true_label_percent",
                            by_label(&SilhouetteError::uncovered_inside_percent)}}
                    : Json()},
      {"lpips", r.lpips ? Json(*r.lpips) : Json("n/a (no LPIPS weights)")},
      {"chamfer", chamfer_json(r.chamfer)},
      {"penetration_paper", to_json(r.penetration_paper)},
      {"penetration_exact", to_json(r.penetration_exact)},
      {"miou", r.miou},
      {"macc", r.macc},
      {"mf1", r.mf1},
      {"labels", labels_json(r)},
      {"garment_offset_error", offset_json(r.garment_offset)},
      {"face_label_miou",
       {{"stage1", r.face_miou_stage1 ? Json(*r.face_miou_stage1) : Json()},
        {"stage2", r.face_miou_stage2 ? Json(*r.face_miou_stage2) : Json()}}},
      {"layers", layers}};
}

std::string to_markdown(const EvalResult& r) {
  std::ostringstream out;
  out << "| PSNR ↑ | SSIM ↑ | LPIPS ↓ | CD (mm) ↓ | PR (%) ↓ | PD (mm) ↓ | PR exact (%) ↓ | mIoU ↑ "
         "| mAcc ↑ | mF1 ↑ |\n"
      << "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"
      << "| " << fmt(r.psnr, 2) << " | " << fmt(r.ssim, 4) << " | "
      << (r.lpips ? fmt(*r.lpips, 4) : std::string("n/a (no LPIPS weights)")) << " | "
      << (r.chamfer ? fmt(r.chamfer->mean_mm, 2) : std::string("n/a (no gt/)")) << " | "
      << fmt(r.penetration_paper.rate_percent, 2) << " | " << fmt(r.penetration_paper.depth_mm, 2)
      << " | " << fmt(r.penetration_exact.rate_percent, 2) << " | " << fmt(r.miou, 4) << " | "
      << fmt(r.macc, 4) << " | " << fmt(r.mf1, 4) << " |\n\n";
  if (r.silhouette) {
    out << "Squared image error within " << r.silhouette->band_px()
        << " px of the true silhouette: " << fmt(100 * r.silhouette->band_share(), 1)
        << " % (on true-background pixels: " << fmt(100 * r.silhouette->background_share(), 1)
        << " %); PSNR outside that band " << fmt(r.silhouette->psnr_outside_band(), 2)
        << " dB. Coverage at α 0.5, of the true silhouette's pixels: "
        << fmt(r.silhouette->covered_outside_percent(), 2) << " % covered outside it, "
        << fmt(r.silhouette->uncovered_inside_percent(), 2) << " % uncovered inside.\n\n";
  }
  out << "| layer | Gaussians | CD (mm) ↓ | CD, seen part (mm) ↓ | below a lower layer (%) ↓ | "
         "offset error median / p90 "
         "(mm) ↓ | height / true height, median (mm) |\n| --- | ---: | ---: | ---: | ---: | ---: "
         "| ---: |\n";
  for (const auto& [name, m] : r.layers) {
    out << "| " << name << " | " << m.gaussians << " | "
        << (m.chamfer ? fmt(m.chamfer->mean_mm, 2) : std::string("n/a")) << " | "
        << (m.chamfer_visible ? fmt(m.chamfer_visible->mean_mm, 2) : std::string("n/a")) << " | "
        << fmt(m.order_violation_percent, 2) << " | "
        << (m.offset && m.offset->measured > 0
                ? fmt(m.offset->median_abs_mm, 2) + " / " + fmt(m.offset->p90_abs_mm, 2)
                : std::string("n/a"))
        << " | "
        << (m.offset && m.offset->measured > 0
                ? fmt(m.offset->median_height_mm, 1) + " / " + fmt(m.offset->median_truth_mm, 1)
                : std::string("n/a"))
        << " |\n";
  }
  if (r.garment_offset && r.garment_offset->measured > 0) {
    out << "\nGarment offset error (all garment Gaussians): median "
        << fmt(r.garment_offset->median_abs_mm, 2) << " mm, 90th percentile "
        << fmt(r.garment_offset->p90_abs_mm, 2) << " mm, mean signed "
        << fmt(r.garment_offset->mean_signed_mm, 2) << " mm.\n";
  }
  if (!r.iou_per_class.empty()) {
    out << "\nIoU per label (true pixels):";
    for (std::size_t c = 1; c < r.iou_per_class.size(); ++c) {
      if (std::isnan(r.iou_per_class[c])) continue;
      out << " " << label_name(static_cast<int>(c)) << " " << fmt(r.iou_per_class[c], 4) << " ("
          << r.truth_pixels_per_class[c] << ")";
    }
    out << ".\n";
  }
  if (r.face_miou_stage1 && r.face_miou_stage2) {
    out << "\nPer-face label mIoU: " << fmt(*r.face_miou_stage1, 4) << " after stage 1, "
        << fmt(*r.face_miou_stage2, 4) << " after stage 2.\n";
  }
  if (r.body_given) {
    out << "\nBody fit vs gt/body.npz: mean joint error " << fmt(r.body_given->joint_mm, 1)
        << " mm, vertex error " << fmt(r.body_given->vertex_mm, 1) << " mm as given (worst joint "
        << r.body_given->worst_joint << " " << fmt(r.body_given->worst_joint_mm, 1) << " mm)";
    if (r.body_refined)
      out << "; " << fmt(r.body_refined->joint_mm, 1) << " mm, "
          << fmt(r.body_refined->vertex_mm, 1) << " mm refined (worst joint "
          << r.body_refined->worst_joint << " " << fmt(r.body_refined->worst_joint_mm, 1) << " mm)";
    out << ".\n";
  }
  return out.str();
}

}  // namespace dama::eval

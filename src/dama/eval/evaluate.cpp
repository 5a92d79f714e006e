#include "dama/eval/evaluate.h"

#include <ATen/ATen.h>
#include <torch/script.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "dama/avatar/avatar_render.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/progress.h"
#include "dama/eval/layer_checks.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/mesh_io.h"
#include "dama/losses/image_losses.h"

namespace fs = std::filesystem;

namespace dama::eval {
namespace {

class Lpips {
 public:
  explicit Lpips(const std::string& path) {
    try {
      module_ = torch::jit::load(path);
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

// (N,3) points of a ground-truth sample cloud, or nullopt when the file is absent.
std::optional<at::Tensor> gt_points(const fs::path& data, const std::string& name) {
  const fs::path path = data / "gt" / ("samples_" + name + ".ply");
  if (!fs::exists(path)) return std::nullopt;
  return io::read_ply_mesh(path).vertices;
}

at::Tensor all_means(const avatar::LayeredAvatar& a, const model::AnchorSurface& s) {
  return avatar::avatar_splats(a, s).geometry.means;
}

}  // namespace

EvalResult evaluate(const avatar::LayeredAvatar& avatar, const fs::path& data,
                    const EvalOptions& o) {
  at::NoGradGuard no_grad;
  const io::Dataset dataset = io::read_dataset(data);
  avatar::BodyReference body = avatar.body;
  if (!o.body_model_path.empty()) body.model_path = o.body_model_path;
  const model::BodyRig rig = avatar::make_rig(body, "avatar.json");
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
    const avatar::AvatarRender render = avatar::render_avatar(avatar, posed.surface, cam);
    const at::Tensor truth = dataset.load_image(v);
    psnr_sum += psnr(render.rgb, truth);
    ssim_sum += losses::ssim(render.rgb, truth).item<double>();
    if (lpips) lpips_sum += (*lpips)(render.rgb, truth);
    if (!dataset.views[v].mask.empty()) confusion.add(render.labels, dataset.load_mask(v));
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

  const at::Tensor means = all_means(avatar, posed.surface);
  if (const auto gt = gt_points(data, "full")) r.chamfer = chamfer(*gt, means);
  const at::Tensor coarse_faces = rig.coarse.faces();
  r.penetration_paper = penetration_paper(means, posed.coarse_vertices, coarse_faces);
  r.penetration_exact = penetration_exact(means, posed.coarse_vertices, coarse_faces);

  const std::vector<LayerOrderCheck> order = check_layer_order(avatar, posed.surface);
  for (std::size_t i = 0; i < avatar.layers.size(); ++i) {
    const auto& layer = avatar.layers[i];
    LayerMetrics& m = r.layers[layer.name];
    m.gaussians = layer.gaussians.size();
    m.order_violation_percent = order[i].height_violation_percent;
    if (const auto gt = gt_points(data, label_name(layer.label))) {
      m.chamfer = chamfer(*gt, model::means(layer.gaussians, posed.surface));
    }
  }
  return r;
}

namespace {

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
                    {"order_violation_percent", m.order_violation_percent}};
  }
  return {{"test_views", r.test_views},
          {"psnr", r.psnr},
          {"ssim", r.ssim},
          {"lpips", r.lpips ? Json(*r.lpips) : Json("n/a (no LPIPS weights)")},
          {"chamfer", chamfer_json(r.chamfer)},
          {"penetration_paper", to_json(r.penetration_paper)},
          {"penetration_exact", to_json(r.penetration_exact)},
          {"miou", r.miou},
          {"macc", r.macc},
          {"mf1", r.mf1},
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
      << fmt(r.macc, 4) << " | " << fmt(r.mf1, 4) << " |\n\n"
      << "| layer | Gaussians | CD (mm) ↓ | below a lower layer (%) ↓ |\n| --- | ---: | ---: | "
         "---: |\n";
  for (const auto& [name, m] : r.layers) {
    out << "| " << name << " | " << m.gaussians << " | "
        << (m.chamfer ? fmt(m.chamfer->mean_mm, 2) : std::string("n/a")) << " | "
        << fmt(m.order_violation_percent, 2) << " |\n";
  }
  return out.str();
}

}  // namespace dama::eval

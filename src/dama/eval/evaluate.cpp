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

// Height of each Gaussian above its face's plane: (N).
at::Tensor face_heights(const model::AnchoredGaussians& g, const model::AnchorSurface& s) {
  const at::Tensor mu = model::means(g, s);
  const at::Tensor q = s.face_quats.index_select(0, g.face_id);
  // Face normal = third axis of the face frame: R(q)·e_z.
  const at::Tensor w = q.select(1, 0), x = q.select(1, 1), y = q.select(1, 2), z = q.select(1, 3);
  const at::Tensor n =
      at::stack({2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)}, 1);
  return ((mu - s.face_centres.index_select(0, g.face_id)) * n).sum(1);
}

// Share (%) of each layer's Gaussians whose height above their face is below the highest
// Gaussian of the layers under it on the same face.
std::vector<double> order_violations(const avatar::LayeredAvatar& a,
                                     const model::AnchorSurface& s) {
  const std::int64_t faces = s.faces.size(0);
  at::Tensor top = at::full({faces}, -std::numeric_limits<float>::infinity());
  std::vector<double> out;
  for (const auto& layer : a.layers) {
    const auto& g = layer.gaussians;
    const at::Tensor h = face_heights(g, s);
    const at::Tensor below = top.index_select(0, g.face_id);
    out.push_back(g.size() ? 100.0 * (h < below).sum().item<double>() / g.size() : 0.0);
    model::raise_face_maximum(top, g.face_id, h);
  }
  return out;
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

  const std::vector<double> violations = order_violations(avatar, posed.surface);
  for (std::size_t i = 0; i < avatar.layers.size(); ++i) {
    const auto& layer = avatar.layers[i];
    LayerMetrics& m = r.layers[layer.name];
    m.gaussians = layer.gaussians.size();
    m.order_violation_percent = violations[i];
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

Json penetration_json(const PenetrationResult& p) {
  return {{"rate_percent", p.rate_percent},
          {"depth_mm", p.depth_mm},
          {"points", p.points},
          {"penetrating", p.penetrating}};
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
          {"penetration_paper", penetration_json(r.penetration_paper)},
          {"penetration_exact", penetration_json(r.penetration_exact)},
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

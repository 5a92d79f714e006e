#include "dama/importer/body_fit.h"

#include <ATen/ATen.h>
#include <torch/optim/adam.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "dama/body/builtin.h"
#include "dama/body/skeleton.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/trimesh.h"
#include "dama/synth/scene.h"

namespace dama::importer {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kOutlier = 0.15;     // m: correspondences further apart are ignored
constexpr double kUnit = 1e4;         // losses in cm²
constexpr double kAttraction = 0.05;  // clothing's weak pull, relative to containment
constexpr double kPosePrior = 0.1;    // per rad², summed over the joints
constexpr double kShapePrior = 0.01;

// The subject as the objective sees it.
struct Target {
  geometry::MeshDistance surface;
  at::Tensor face_labels;   // (F) int64
  at::Tensor face_normals;  // (F,3) float32
  at::Tensor skin_points;   // (S,3) float32 area samples of the skin faces (S may be 0)
};

// Optimised leaves and what stays fixed.
struct Variables {
  at::Tensor orient, body_pose, betas, transl;  // (3), (63), (B), (3)
  at::Tensor fixed_pose;                        // (33,3) jaw, eyes, hands
  at::Tensor expression;                        // (E)
  at::Tensor body_pose_start;                   // (63) the prior's centre
  at::Tensor betas_start;                       // (B)

  std::vector<at::Tensor> leaves() const { return {orient, body_pose, betas, transl}; }
  body::PosedBody pose(const body::BodyModel& m) const {
    const at::Tensor full =
        at::cat({orient.view({1, 3}), body_pose.view({21, 3}), fixed_pose}).unsqueeze(0);
    return m.forward(full, at::cat({betas, expression}).unsqueeze(0), transl.view({1, 3}));
  }
  body::BodyParams params(const body::BodyParams& like) const {
    body::BodyParams p = like;
    p.global_orient = orient.detach().clone();
    p.body_pose = body_pose.detach().clone();
    p.betas = betas.detach().clone();
    p.transl = transl.detach().clone();
    if (expression.numel() > 0) p.expression = expression.detach().clone();
    return p;
  }
};

struct Terms {
  at::Tensor total;
  double skin_cm2 = 0, outside_cm2 = 0;
};

Terms objective(const body::BodyModel& model, const Variables& x, const Target& t) {
  const body::PosedBody posed = x.pose(model);
  const at::Tensor v = posed.vertices.squeeze(0);  // (V,3)
  at::Tensor c, n, label;
  {
    at::NoGradGuard no_grad;
    const geometry::ClosestPoints cp = t.surface.closest_points(v.detach());
    c = cp.points;
    label = t.face_labels.index_select(0, cp.faces);
    n = t.face_normals.index_select(0, cp.faces);
  }
  const at::Tensor d = v - c;
  const at::Tensor near = (d.detach().norm(2, 1) < kOutlier).to(at::kFloat);
  const at::Tensor skin = (label == kSkin).to(at::kFloat) * near;
  const at::Tensor cloth = (label != kSkin).to(at::kFloat);
  const double count = static_cast<double>(v.size(0));
  const at::Tensor on_skin = (skin * d.pow(2).sum(1)).sum() / count;
  const at::Tensor height = (d * n).sum(1);  // > 0: outside the clothed surface
  const at::Tensor outside = (cloth * at::relu(height).pow(2)).sum() / count;
  const at::Tensor drawn = (cloth * near * height.pow(2)).sum() / count;
  at::Tensor total = on_skin + outside + kAttraction * drawn;
  if (t.skin_points.size(0) > 0) {
    at::Tensor nearest;
    {
      at::NoGradGuard no_grad;
      nearest = geometry::PointIndex(v.detach()).nearest(t.skin_points);
    }
    const at::Tensor e = t.skin_points - v.index_select(0, nearest);
    const at::Tensor nb = posed.normals.squeeze(0).index_select(0, nearest).detach();
    const at::Tensor ok = (e.detach().norm(2, 1) < kOutlier).to(at::kFloat);
    total = total + (ok * ((e * nb).sum(1).pow(2) + 0.1 * e.pow(2).sum(1))).mean();
  }
  Terms out;
  out.skin_cm2 = on_skin.item<double>() * kUnit;
  out.outside_cm2 = outside.item<double>() * kUnit;
  out.total = total * kUnit + kPosePrior * (x.body_pose - x.body_pose_start).pow(2).sum() +
              kShapePrior * (x.betas - x.betas_start).pow(2).sum();
  return out;
}

double optimise(const body::BodyModel& model, Variables& x, const Target& t, int iterations,
                double lr, const std::string& stage) {
  std::vector<at::Tensor> leaves = x.leaves();
  for (auto& l : leaves) l.set_requires_grad(true);
  torch::optim::Adam adam({leaves[0], leaves[1], leaves[2], leaves[3]},
                          torch::optim::AdamOptions(lr));
  ProgressBar bar(stage, iterations);
  double loss = 0;
  for (int it = 0; it < iterations; ++it) {
    // The rate decays to a tenth over the run, so the last steps settle the fit.
    const double rate = lr * std::pow(0.1, static_cast<double>(it) / std::max(1, iterations));
    for (auto& g : adam.param_groups()) {
      static_cast<torch::optim::AdamOptions&>(g.options()).lr(rate);
    }
    const Terms terms = objective(model, x, t);
    adam.zero_grad();
    terms.total.backward();
    adam.step();
    loss = terms.total.item<double>();
    bar.update(it + 1,
               {{"loss", loss}, {"skin cm2", terms.skin_cm2}, {"out cm2", terms.outside_cm2}});
  }
  bar.finish();
  for (auto& l : leaves) l.set_requires_grad(false);
  at::NoGradGuard no_grad;
  return objective(model, x, t).total.item<double>();
}

// Yaw (about +y) that turns the body's left–right axis (+x) onto the subject's principal
// horizontal axis.
double principal_yaw(const at::Tensor& points) {
  const at::Tensor xz = at::stack({points.select(1, 0), points.select(1, 2)}, 1).to(at::kDouble);
  const at::Tensor centred = xz - xz.mean(0);
  const at::Tensor cov = at::matmul(centred.t(), centred) / static_cast<double>(xz.size(0));
  const double a = cov[0][0].item<double>(), b = cov[0][1].item<double>(),
               c = cov[1][1].item<double>();
  const double angle = 0.5 * std::atan2(2 * b, a - c);  // major axis direction in (x, z)
  // R_y(θ) maps +x to (cos θ, 0, −sin θ).
  return -angle;
}

Variables start_variables(const body::BodyModel& model, const body::BodyParams& like) {
  Variables x;
  const at::Tensor full = model.full_pose(like).to(at::kFloat);  // (55,3)
  x.orient = like.global_orient.to(at::kFloat).clone();
  x.body_pose = like.body_pose.to(at::kFloat).clone();
  x.fixed_pose = full.slice(0, 22).contiguous();
  const at::Tensor shape = model.shape_vector(like).to(at::kFloat);
  x.betas = shape.slice(0, 0, model.num_betas()).clone();
  x.expression = shape.slice(0, model.num_betas()).clone();
  x.transl = like.transl.to(at::kFloat).clone();
  x.body_pose_start = x.body_pose.clone();
  x.betas_start = x.betas.clone();
  return x;
}

// Translation that puts the posed body's soles on the floor below the subject's centre.
void place_on_floor(const body::BodyModel& model, Variables& x, const at::Tensor& centre_xz) {
  at::NoGradGuard no_grad;
  x.transl.zero_();
  const at::Tensor v = x.pose(model).vertices.squeeze(0);
  const at::Tensor lo = std::get<0>(v.min(0)), hi = std::get<0>(v.max(0));
  const at::Tensor mid = (lo + hi) * 0.5;
  x.transl[0] = centre_xz[0] - mid[0];
  x.transl[1] = -lo[1];
  x.transl[2] = centre_xz[1] - mid[2];
}

std::string degrees(double rad) {
  char s[32];
  std::snprintf(s, sizeof s, "%.1f°", rad * 180 / kPi);
  return s;
}

void set_arms_down(at::Tensor& body_pose, double angle) {
  body_pose[3 * (body::kLeftShoulder - 1) + 2] = -angle;
  body_pose[3 * (body::kRightShoulder - 1) + 2] = angle;
}

}  // namespace

BodyFitReport fit_body(const body::BodyModel& model, const at::Tensor& vertices,
                       const at::Tensor& faces, const at::Tensor& face_labels,
                       const BodyFitOptions& o, const body::BodyParams* start) {
  require(o.iterations >= 0 && o.start_iterations >= 0, "body fit", "iterations must be >= 0");
  const auto t0 = Clock::now();
  Target target{geometry::MeshDistance(vertices, faces), face_labels.to(at::kLong).contiguous(),
                geometry::face_normals(vertices, faces).contiguous(), at::zeros({0, 3})};
  const at::Tensor skin_faces = (target.face_labels == kSkin).nonzero().view(-1);
  if (skin_faces.numel() > 0 && o.skin_samples > 0) {
    synth::ColoredMesh skin;
    skin.mesh.vertices = vertices;
    skin.mesh.faces = faces.index_select(0, skin_faces);
    skin.colors = at::zeros_like(vertices);
    target.skin_points = synth::sample_surface(skin, o.skin_samples, o.seed).points;
  }

  BodyFitReport report;
  Variables best;
  double best_loss = std::numeric_limits<double>::infinity();
  if (start) {
    best = start_variables(model, *start);
    report.start = "the given fit";
  } else {
    const at::Tensor lo = std::get<0>(vertices.min(0)), hi = std::get<0>(vertices.max(0));
    const at::Tensor centre_xz =
        at::stack({(lo[0] + hi[0]) * 0.5, (lo[2] + hi[2]) * 0.5}).to(at::kFloat);
    const double height = (hi[1] - lo[1]).item<double>();
    const double yaw = principal_yaw(vertices);
    body::BodyParams zero;
    zero.betas = at::zeros({model.num_betas()});
    // The built-in body's first coefficient is its stature; hair and shoes add a few cm.
    if (model.name().rfind("builtin", 0) == 0) {
      zero.betas = body::builtin_betas(std::max(0.5, height - 0.03));
    }
    int candidate = 0;
    for (const double arms : {0.0, kPi / 4}) {
      for (const double turn : {0.0, kPi}) {
        Variables x = start_variables(model, zero);
        x.orient[1] = static_cast<float>(yaw + turn);
        set_arms_down(x.body_pose, arms);
        x.body_pose_start = x.body_pose.clone();
        place_on_floor(model, x, centre_xz);
        const double loss = optimise(model, x, target, o.start_iterations, 2 * o.learning_rate,
                                     "body fit: start " + std::to_string(++candidate) + "/4");
        const std::string name =
            std::string(arms == 0 ? "T-pose" : "A-pose") + " arms, yaw " + degrees(yaw + turn);
        log_info("import: body fit start ", name, ": loss ", loss);
        if (loss < best_loss) {
          best_loss = loss;
          best = x;
          report.start = name;
        }
      }
    }
  }
  report.loss = optimise(model, best, target, o.iterations, o.learning_rate, "body fit");
  report.iterations = o.iterations + (start ? 0 : 4 * o.start_iterations);
  const body::BodyParams like = start ? *start : body::BodyParams();
  report.params = best.params(like);

  // Quality: skin distances to the fitted surface, body vertices outside the clothing or skin.
  at::NoGradGuard no_grad;
  const body::PosedBody posed = best.pose(model);
  const at::Tensor bv = posed.vertices.squeeze(0);
  if (target.skin_points.size(0) > 0) {
    const at::Tensor dist =
        geometry::MeshDistance(bv, model.faces()).distance(target.skin_points) * 1000;
    report.skin_mean_mm = dist.mean().item<double>();
    report.skin_p95_mm = at::quantile(dist.to(at::kDouble), 0.95).item<double>();
  }
  const geometry::ClosestPoints cp = target.surface.closest_points(bv);
  const at::Tensor label = target.face_labels.index_select(0, cp.faces);
  const at::Tensor h = ((bv - cp.points) * target.face_normals.index_select(0, cp.faces)).sum(1);
  const auto percent_outside = [&](const at::Tensor& which) {
    const int64_t n = which.sum().item<int64_t>();
    return n == 0 ? 0.0 : 100.0 * (which & (h > 0.002)).sum().item<double>() / n;
  };
  report.outside_percent = percent_outside(label != kSkin);
  report.outside_skin_percent = percent_outside(label == kSkin);
  report.seconds = seconds_since(t0);
  std::string why;
  if (target.skin_points.size(0) == 0) why += "no skin part to fit to; ";
  if (report.skin_mean_mm > 15)
    why += "skin lies " + std::to_string(report.skin_mean_mm) + " mm from the body on average; ";
  if (report.skin_p95_mm > 40) why += "5 % of the skin lies over 40 mm from the body; ";
  if (report.outside_percent > 10)
    why +=
        std::to_string(report.outside_percent) + " % of the body under clothing pokes out of it; ";
  report.poor = !why.empty();
  report.verdict = report.poor ? "poor: " + why.substr(0, why.size() - 2) : "good";
  return report;
}

}  // namespace dama::importer

#include "dama/eval/metrics.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/trimesh.h"

namespace dama::eval {

double psnr(const at::Tensor& image, const at::Tensor& reference) {
  require(image.sizes() == reference.sizes(), "psnr", "images differ in size");
  const double mse =
      (image.to(at::kDouble) - reference.to(at::kDouble)).pow(2).mean().item<double>();
  return mse > 0 ? 10.0 * std::log10(1.0 / mse) : std::numeric_limits<double>::infinity();
}

void SilhouetteError::add(const at::Tensor& image, const at::Tensor& reference,
                          const at::Tensor& foreground) {
  require(image.sizes() == reference.sizes() && image.dim() == 3, "silhouette error",
          "images differ in size");
  require(foreground.dim() == 2 && foreground.size(0) == image.size(0) &&
              foreground.size(1) == image.size(1),
          "silhouette error", "mask and image differ in size");
  const auto se = (image.to(at::kDouble) - reference.to(at::kDouble)).pow(2).mean(2);  // (H,W)
  const auto fg = foreground.to(at::kFloat).view({1, 1, foreground.size(0), foreground.size(1)});
  const int k = 2 * band_px_ + 1;
  const auto any_fg = at::max_pool2d(fg, {k, k}, {1, 1}, {band_px_, band_px_}).squeeze() > 0.5;
  const auto all_fg = -at::max_pool2d(-fg, {k, k}, {1, 1}, {band_px_, band_px_}).squeeze() > 0.5;
  const auto band = any_fg.logical_and(all_fg.logical_not());
  total_ += se.sum().item<double>();
  band_ += se.masked_select(band).sum().item<double>();
  background_ += se.masked_select(foreground.logical_not()).sum().item<double>();
  pixels_ += se.numel();
  band_pixels_ += band.sum().item<std::int64_t>();
}

namespace {

// Counts (kNumLabels) of the labels of `labels` (H,W) at the pixels where `where` (H,W) holds.
std::vector<std::int64_t> label_counts(const at::Tensor& labels, const at::Tensor& where) {
  const auto counts = at::bincount(labels.masked_select(where), {}, kNumLabels).contiguous();
  return {counts.data_ptr<std::int64_t>(), counts.data_ptr<std::int64_t>() + kNumLabels};
}

void accumulate(std::vector<std::int64_t>& sum, const std::vector<std::int64_t>& add) {
  sum.resize(add.size(), 0);
  for (std::size_t i = 0; i < add.size(); ++i) sum[i] += add[i];
}

double total(const std::vector<std::int64_t>& counts) {
  return static_cast<double>(std::accumulate(counts.begin(), counts.end(), std::int64_t{0}));
}

double count_of(const std::vector<std::int64_t>& counts, int label) {
  return label >= 0 && label < static_cast<int>(counts.size()) ? static_cast<double>(counts[label])
                                                               : 0.0;
}

}  // namespace

void SilhouetteError::add_coverage(const at::Tensor& covered, const at::Tensor& truth,
                                   const at::Tensor& rendered) {
  require(covered.sizes() == truth.sizes() && covered.dim() == 2 &&
              (!rendered.defined() || rendered.sizes() == truth.sizes()),
          "silhouette coverage", "coverage, rendered labels and mask differ in size");
  const at::Tensor t = truth.to(at::kLong);
  const at::Tensor r = rendered.defined() ? rendered.to(at::kLong) : at::zeros_like(t);
  for (const auto* labels : {&t, &r}) {
    require(
        labels->min().item<std::int64_t>() >= 0 && labels->max().item<std::int64_t>() < kNumLabels,
        "silhouette coverage", "a label outside 0.." + std::to_string(kNumLabels - 1));
  }
  const at::Tensor c = covered.to(at::kBool), inside = t > 0;
  foreground_ += inside.sum().item<std::int64_t>();
  accumulate(covered_outside_, label_counts(r, c.logical_and(inside.logical_not())));
  accumulate(uncovered_inside_, label_counts(t, inside.logical_and(c.logical_not())));
}

double SilhouetteError::covered_outside_percent() const {
  return foreground_ > 0 ? 100.0 * total(covered_outside_) / foreground_ : 0;
}

double SilhouetteError::uncovered_inside_percent() const {
  return foreground_ > 0 ? 100.0 * total(uncovered_inside_) / foreground_ : 0;
}

double SilhouetteError::covered_outside_percent(int label) const {
  return foreground_ > 0 ? 100.0 * count_of(covered_outside_, label) / foreground_ : 0;
}

double SilhouetteError::uncovered_inside_percent(int label) const {
  return foreground_ > 0 ? 100.0 * count_of(uncovered_inside_, label) / foreground_ : 0;
}

double SilhouetteError::band_share() const {
  return total_ > 0 ? band_ / total_ : 0;
}

double SilhouetteError::background_share() const {
  return total_ > 0 ? background_ / total_ : 0;
}

double SilhouetteError::psnr_outside_band() const {
  const double mse = (total_ - band_) / std::max<std::int64_t>(1, pixels_ - band_pixels_);
  return mse > 0 ? 10.0 * std::log10(1.0 / mse) : std::numeric_limits<double>::infinity();
}

namespace {

double mean_nearest_mm(const at::Tensor& from, const at::Tensor& to) {
  const geometry::PointIndex index(to.to(at::kFloat).contiguous());
  const auto [idx, d2] = index.knn(from.to(at::kFloat).contiguous(), 1);
  return 1000.0 * d2.to(at::kDouble).sqrt().mean().item<double>();
}

}  // namespace

ChamferResult chamfer(const at::Tensor& a, const at::Tensor& b) {
  require(a.size(0) > 0 && b.size(0) > 0, "chamfer", "empty point set");
  ChamferResult r;
  r.a_to_b_mm = mean_nearest_mm(a, b);
  r.b_to_a_mm = mean_nearest_mm(b, a);
  r.mean_mm = 0.5 * (r.a_to_b_mm + r.b_to_a_mm);
  return r;
}

PenetrationResult penetration_from_distances(const at::Tensor& d) {
  PenetrationResult r;
  r.points = d.numel();
  const auto inside = d < 0;
  r.penetrating = inside.sum().item<std::int64_t>();
  if (r.points > 0) r.rate_percent = 100.0 * r.penetrating / r.points;
  if (r.penetrating > 0)
    r.depth_mm = -1000.0 * d.masked_select(inside).to(at::kDouble).mean().item<double>();
  return r;
}

PenetrationResult penetration_paper(const at::Tensor& points, const at::Tensor& vertices,
                                    const at::Tensor& faces) {
  const auto v = vertices.to(at::kFloat).contiguous();
  const auto centres = geometry::face_centres(v, faces);
  const auto normals = geometry::face_normals(v, faces);
  const geometry::PointIndex index(centres);
  const auto p = points.to(at::kFloat).contiguous();
  const auto k = index.nearest(p);
  const auto d = ((p.to(at::kDouble) - centres.index_select(0, k).to(at::kDouble)) *
                  normals.index_select(0, k).to(at::kDouble))
                     .sum(1);
  return penetration_from_distances(d);
}

PenetrationResult penetration_exact(const at::Tensor& points, const at::Tensor& vertices,
                                    const at::Tensor& faces) {
  const geometry::MeshDistance distance(vertices.to(at::kDouble), faces);
  return penetration_from_distances(distance.signed_distance(points.to(at::kDouble)));
}

Confusion::Confusion(int classes)
    : classes_(classes), matrix_(at::zeros({classes, classes}, at::kLong)) {}

void Confusion::add(const at::Tensor& predicted, const at::Tensor& truth) {
  require(predicted.sizes() == truth.sizes(), "confusion", "label images differ in size");
  const auto p = predicted.to(at::kLong).reshape(-1), t = truth.to(at::kLong).reshape(-1);
  require(p.numel() == 0 ||
              (p.min().item<std::int64_t>() >= 0 && p.max().item<std::int64_t>() < classes_ &&
               t.min().item<std::int64_t>() >= 0 && t.max().item<std::int64_t>() < classes_),
          "confusion", "label outside 0.." + std::to_string(classes_ - 1));
  matrix_ += at::bincount(t * classes_ + p, {}, classes_ * classes_).view({classes_, classes_});
}

std::vector<double> Confusion::iou_per_class() const {
  const auto m = matrix_.to(at::kDouble);
  const auto tp = m.diagonal(), truth = m.sum(1), pred = m.sum(0);
  std::vector<double> out(classes_);
  for (int c = 0; c < classes_; ++c) {
    const double u = truth[c].item<double>() + pred[c].item<double>() - tp[c].item<double>();
    out[c] = u > 0 ? tp[c].item<double>() / u : std::nan("");
  }
  return out;
}

namespace {

// Mean over foreground classes present in truth or prediction of f(tp, truth, pred).
template <typename F>
double class_mean(const at::Tensor& matrix, int classes, F f) {
  const auto m = matrix.to(at::kDouble);
  const auto tp = m.diagonal(), truth = m.sum(1), pred = m.sum(0);
  double sum = 0;
  int n = 0;
  for (int c = 1; c < classes; ++c) {
    const double t = truth[c].item<double>(), p = pred[c].item<double>();
    if (t + p == 0) continue;
    sum += f(tp[c].item<double>(), t, p);
    ++n;
  }
  return n ? sum / n : std::nan("");
}

}  // namespace

double Confusion::miou() const {
  return class_mean(matrix_, classes_,
                    [](double tp, double t, double p) { return tp / (t + p - tp); });
}
double Confusion::macc() const {
  return class_mean(matrix_, classes_,
                    [](double tp, double t, double) { return t > 0 ? tp / t : 0.0; });
}
double Confusion::mf1() const {
  return class_mean(matrix_, classes_,
                    [](double tp, double t, double p) { return 2 * tp / (t + p); });
}

}  // namespace dama::eval

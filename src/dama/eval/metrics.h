#pragma once
// Evaluation metrics as in the paper (REFERENCE.md §C, §G): image quality, geometry, body
// penetration and segmentation. Lengths in metres in, millimetres out where the name says _mm.
#include <ATen/core/Tensor.h>

#include <vector>

namespace dama::eval {

// PSNR in dB of images (H,W,3) in [0,1] (optionally only where mask (H,W) is true).
double psnr(const at::Tensor& image, const at::Tensor& reference);

// Where the squared image error lies relative to the true silhouette: pixels within `band_px`
// of a foreground/background change of the mask (a (2·band_px+1)² neighbourhood holding both),
// and the true-background pixels (the render spills over the silhouette). Accumulated over
// images; shares of the pooled squared error.
class SilhouetteError {
 public:
  explicit SilhouetteError(int band_px = 2) : band_px_(band_px) {}
  // image, reference: (H,W,3) in [0,1]; foreground: (H,W) bool, the true silhouette.
  void add(const at::Tensor& image, const at::Tensor& reference, const at::Tensor& foreground);
  // Coverage of the true silhouette: covered (H,W) bool, the pixels the render covers (its
  // accumulated α > 0.5); truth (H,W) integer, the true label mask (0: background); rendered
  // (H,W) integer or undefined, the label the render shows at each pixel, for the per-label
  // shares (a render without labels counts its covered pixels under label 0). A render whose
  // outline is too wide covers true background; one too narrow leaves true foreground uncovered.
  // Labels in [0, kNumLabels).
  void add_coverage(const at::Tensor& covered, const at::Tensor& truth,
                    const at::Tensor& rendered = {});
  int band_px() const { return band_px_; }
  // Of the true silhouette's pixels (in %): covered pixels outside it, uncovered ones inside;
  // with a label, only the covered pixels the render shows with it / the uncovered pixels whose
  // true label it is.
  double covered_outside_percent() const;
  double uncovered_inside_percent() const;
  double covered_outside_percent(int label) const;
  double uncovered_inside_percent(int label) const;
  double band_share() const;         // of the squared error, within the band
  double background_share() const;   // of the squared error, on true-background pixels
  double psnr_outside_band() const;  // PSNR over the pixels outside the band

 private:
  int band_px_;
  double total_ = 0, band_ = 0, background_ = 0;
  std::int64_t pixels_ = 0, band_pixels_ = 0;
  std::int64_t foreground_ = 0;
  std::vector<std::int64_t> covered_outside_, uncovered_inside_;  // per label
};

struct ChamferResult {
  double mean_mm = 0;    // (a→b + b→a) / 2
  double a_to_b_mm = 0;  // mean distance from each point of a to its nearest in b
  double b_to_a_mm = 0;
};
// Two-way Chamfer distance between point sets a (N,3) and b (M,3), metres in.
ChamferResult chamfer(const at::Tensor& a, const at::Tensor& b);

struct PenetrationResult {
  double rate_percent = 0;  // share of points with d < 0
  double depth_mm = 0;      // mean −d over those (0 when none)
  std::int64_t points = 0;
  std::int64_t penetrating = 0;
};
// The paper's metric: d_j = (p_j − c_k)·n_k with k the body face whose centre is nearest.
// points (N,3); body vertices (V,3), faces (F,3) of the non-subdivided posed body.
PenetrationResult penetration_paper(const at::Tensor& points, const at::Tensor& vertices,
                                    const at::Tensor& faces);
// The exact signed distance to the closed body mesh.
PenetrationResult penetration_exact(const at::Tensor& points, const at::Tensor& vertices,
                                    const at::Tensor& faces);
PenetrationResult penetration_from_distances(const at::Tensor& signed_distances);

// Label confusion accumulated over images; classes 0..K−1 (0 = background).
class Confusion {
 public:
  explicit Confusion(int classes);
  // predicted, truth: (H,W) integer label images of equal size.
  void add(const at::Tensor& predicted, const at::Tensor& truth);
  // Means over classes 1..K−1 that occur in the truth or the prediction.
  double miou() const;
  double macc() const;
  double mf1() const;
  std::vector<double> iou_per_class() const;            // NaN where the class never occurs
  const at::Tensor& matrix() const { return matrix_; }  // (K,K) int64, [truth][predicted]

 private:
  int classes_;
  at::Tensor matrix_;
};

}  // namespace dama::eval

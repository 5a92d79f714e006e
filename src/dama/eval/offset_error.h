#pragma once
// How far each garment Gaussian stands off the body compared with the true garment: the height
// h = (μ − p)·n̂ of its mean above its anchor point p = Σ b v along the interpolated normal n̂,
// against the ray parameter t at which p + t·n̂ first meets the true layer surface. Signed error
// h − t (positive: too far out). Histograms as data and as a PNG.
#include <ATen/core/Tensor.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "dama/geometry/mesh_distance.h"
#include "dama/model/anchored.h"

namespace dama::eval {

struct OffsetError {
  std::int64_t gaussians = 0;  // in the layer
  std::int64_t measured = 0;   // whose normal ray meets the true surface within max_height
  double median_abs_mm = 0;    // of |h − t|
  double p90_abs_mm = 0;
  double mean_signed_mm = 0;    // of h − t
  double median_height_mm = 0;  // of h (the reconstruction)
  double median_truth_mm = 0;   // of t (the truth)
  at::Tensor heights_mm;        // (measured) float32 h
  at::Tensor truth_mm;          // (measured) float32 t
  at::Tensor errors_mm;         // (measured) float32 h − t
};

// The statistics of measured heights and true heights (M) in mm, of a set of `gaussians`.
OffsetError summarise_offsets(const at::Tensor& heights_mm, const at::Tensor& truth_mm,
                              std::int64_t gaussians);

// truth: distance structure of the true layer mesh; max_height: longest ray examined (m).
OffsetError offset_error(const model::AnchoredGaussians& gaussians,
                         const model::AnchorSurface& surface, const geometry::MeshDistance& truth,
                         double max_height = 0.15);

// Counts of `errors_mm` in `bins` equal bins over [−range_mm, range_mm], the outer bins
// collecting everything beyond.
std::vector<std::int64_t> histogram(const at::Tensor& errors_mm, double range_mm, int bins);

struct HistogramRow {
  std::string name;
  std::array<std::uint8_t, 3> color{};
  std::vector<std::int64_t> counts;
};
// One row of bars per layer (normalised to its tallest bar), a white line at 0 and grey ticks
// every `tick_bins` bins. Written atomically.
void write_histogram_png(const std::filesystem::path& path, const std::vector<HistogramRow>& rows,
                         int tick_bins);

}  // namespace dama::eval

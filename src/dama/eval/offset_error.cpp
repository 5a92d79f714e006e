#include "dama/eval/offset_error.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/io/image.h"

namespace dama::eval {
namespace {

double sorted_quantile(const at::Tensor& sorted, double q) {
  const std::int64_t n = sorted.numel();
  if (n == 0) return std::nan("");
  const double pos = q * static_cast<double>(n - 1);
  const auto lo = static_cast<std::int64_t>(std::floor(pos));
  const std::int64_t hi = std::min(lo + 1, n - 1);
  const double a = sorted[lo].item<double>(), b = sorted[hi].item<double>();
  return a + (pos - static_cast<double>(lo)) * (b - a);
}

double median_of(const at::Tensor& values) {
  return sorted_quantile(std::get<0>(values.to(at::kDouble).sort()), 0.5);
}

}  // namespace

OffsetError summarise_offsets(const at::Tensor& heights_mm, const at::Tensor& truth_mm,
                              std::int64_t gaussians) {
  OffsetError r;
  r.gaussians = gaussians;
  r.heights_mm = heights_mm.to(at::kFloat);
  r.truth_mm = truth_mm.to(at::kFloat);
  r.errors_mm = r.heights_mm - r.truth_mm;
  r.measured = r.errors_mm.numel();
  if (r.measured == 0) return r;
  const auto abs_sorted = std::get<0>(r.errors_mm.abs().to(at::kDouble).sort());
  r.median_abs_mm = sorted_quantile(abs_sorted, 0.5);
  r.p90_abs_mm = sorted_quantile(abs_sorted, 0.9);
  r.mean_signed_mm = r.errors_mm.to(at::kDouble).mean().item<double>();
  r.median_height_mm = median_of(r.heights_mm);
  r.median_truth_mm = median_of(r.truth_mm);
  return r;
}

OffsetError offset_error(const model::AnchoredGaussians& g, const model::AnchorSurface& surface,
                         const geometry::MeshDistance& truth, double max_height) {
  at::NoGradGuard no_grad;
  if (g.size() == 0) return summarise_offsets(at::zeros({0}), at::zeros({0}), 0);
  const auto p = model::surface_points(g, surface);
  const auto n = model::interpolated_normals(g, surface);
  const auto h = ((model::means(g, surface) - p) * n).sum(1);
  const auto t = truth.ray_hits(p, n, max_height);
  const auto hit = ~at::isnan(t);
  return summarise_offsets(h.masked_select(hit) * 1000, t.masked_select(hit) * 1000, g.size());
}

std::vector<std::int64_t> histogram(const at::Tensor& errors_mm, double range_mm, int bins) {
  require(bins > 0 && range_mm > 0, "histogram", "needs bins > 0 and range > 0");
  std::vector<std::int64_t> counts(static_cast<std::size_t>(bins), 0);
  const auto e = errors_mm.to(at::kDouble).contiguous();
  const double* x = e.data_ptr<double>();
  for (std::int64_t i = 0; i < e.numel(); ++i) {
    const double u = (x[i] + range_mm) / (2 * range_mm) * bins;
    const int b = static_cast<int>(std::clamp(std::floor(u), 0.0, bins - 1.0));
    ++counts[static_cast<std::size_t>(b)];
  }
  return counts;
}

void write_histogram_png(const std::filesystem::path& path, const std::vector<HistogramRow>& rows,
                         int tick_bins) {
  require(!rows.empty(), path.string(), "no histogram rows to draw");
  const int bins = static_cast<int>(rows.front().counts.size());
  constexpr int kBarWidth = 8, kRowHeight = 80, kGap = 6;
  const int width = bins * kBarWidth, height = static_cast<int>(rows.size()) * (kRowHeight + kGap);
  auto img = at::full({height, width, 3}, 24, at::kByte);
  auto px = img.accessor<std::uint8_t, 3>();
  auto fill = [&](int y0, int y1, int x0, int x1, std::array<std::uint8_t, 3> c) {
    for (int y = std::max(0, y0); y < std::min(height, y1); ++y)
      for (int x = std::max(0, x0); x < std::min(width, x1); ++x)
        for (int k = 0; k < 3; ++k) px[y][x][k] = c[k];
  };
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const int top = static_cast<int>(r) * (kRowHeight + kGap), bottom = top + kRowHeight;
    const auto& counts = rows[r].counts;
    require(static_cast<int>(counts.size()) == bins, path.string(),
            "histogram rows must have the same number of bins");
    const std::int64_t peak =
        std::max<std::int64_t>(1, *std::max_element(counts.begin(), counts.end()));
    for (int b = 0; b < bins; ++b) {
      if (tick_bins > 0 && b % tick_bins == 0)
        fill(top, bottom, b * kBarWidth, b * kBarWidth + 1, {80, 80, 80});
      const int bar =
          static_cast<int>(std::lround(static_cast<double>(counts[b]) / peak * (kRowHeight - 4)));
      fill(bottom - bar, bottom, b * kBarWidth + 1, (b + 1) * kBarWidth - 1, rows[r].color);
    }
    fill(top, bottom, width / 2 - 1, width / 2 + 1, {255, 255, 255});
  }
  io::write_png(path, img);
}

}  // namespace dama::eval

#include "dama/geometry/knn.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>
#include <vector>

namespace dama::geometry {

struct PointIndex::Impl {
  struct Cloud {
    std::vector<float> xyz;
    size_t kdtree_get_point_count() const { return xyz.size() / 3; }
    float kdtree_get_pt(size_t i, size_t d) const { return xyz[3 * i + d]; }
    template <class Box>
    bool kdtree_get_bbox(Box&) const {
      return false;
    }
  };
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>,
                                                   Cloud, 3, uint32_t>;
  Cloud cloud;
  std::unique_ptr<Tree> tree;
};

PointIndex::PointIndex(const at::Tensor& points) : impl_(std::make_unique<Impl>()) {
  const at::Tensor p = points.detach().to(at::kCPU, at::kFloat).contiguous().view({-1, 3});
  impl_->cloud.xyz.assign(p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
  impl_->tree =
      std::make_unique<Impl::Tree>(3, impl_->cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  impl_->tree->buildIndex();
}

PointIndex::~PointIndex() = default;
PointIndex::PointIndex(PointIndex&&) noexcept = default;
PointIndex& PointIndex::operator=(PointIndex&&) noexcept = default;

int64_t PointIndex::size() const {
  return static_cast<int64_t>(impl_->cloud.kdtree_get_point_count());
}

std::pair<at::Tensor, at::Tensor> PointIndex::knn(const at::Tensor& queries, int64_t k) const {
  const at::Tensor q = queries.detach().to(at::kCPU, at::kFloat).contiguous().view({-1, 3});
  const int64_t Q = q.size(0);
  k = std::max<int64_t>(0, std::min(k, size()));
  at::Tensor idx = at::empty({Q, k}, at::kLong);
  at::Tensor dist = at::empty({Q, k}, at::kFloat);
  if (k == 0 || Q == 0) return {idx, dist};
  const float* qp = q.data_ptr<float>();
  int64_t* ip = idx.data_ptr<int64_t>();
  float* dp = dist.data_ptr<float>();
  at::parallel_for(0, Q, 256, [&](int64_t begin, int64_t end) {
    std::vector<uint32_t> found(static_cast<size_t>(k));
    for (int64_t i = begin; i < end; ++i) {
      const size_t n =
          impl_->tree->knnSearch(qp + 3 * i, static_cast<size_t>(k), found.data(), dp + k * i);
      for (size_t j = 0; j < static_cast<size_t>(k); ++j) {
        ip[k * i + j] = j < n ? static_cast<int64_t>(found[j]) : -1;
      }
    }
  });
  return {idx, dist};
}

at::Tensor PointIndex::nearest(const at::Tensor& queries) const {
  return knn(queries, 1).first.view({-1});
}

}  // namespace dama::geometry

namespace dama::geometry {

PlaneIndex::PlaneIndex(const at::Tensor& points) {
  const at::Tensor p = points.detach().to(at::kCPU, at::kFloat).contiguous().view({-1, 2});
  xy_.assign(p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
  const int64_t n = size();
  std::vector<int64_t> finite;
  finite.reserve(static_cast<size_t>(n));
  double x1 = 0, y1 = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double x = xy_[2 * i], y = xy_[2 * i + 1];
    if (!std::isfinite(x) || !std::isfinite(y)) continue;
    if (finite.empty()) {
      x0_ = x1 = x;
      y0_ = y1 = y;
    }
    x0_ = std::min(x0_, x), x1 = std::max(x1, x);
    y0_ = std::min(y0_, y), y1 = std::max(y1, y);
    finite.push_back(i);
  }
  if (finite.empty()) return;
  // About four points per bucket over the bounding box (a line of points: four per bucket along
  // it), so that the buckets number fewer than the points.
  const double w = x1 - x0_, h = y1 - y0_, m = static_cast<double>(finite.size());
  cell_ = std::max(std::sqrt(4.0 * w * h / m), 4.0 * std::max(w, h) / m);
  if (!(cell_ > 0)) cell_ = 1;
  nx_ = static_cast<int64_t>(w / cell_) + 1;
  ny_ = static_cast<int64_t>(h / cell_) + 1;
  std::vector<int64_t> bucket(finite.size());
  cell_start_.assign(static_cast<size_t>(nx_ * ny_ + 1), 0);
  for (size_t k = 0; k < finite.size(); ++k) {
    const int64_t i = finite[k];
    const int64_t cx = std::min(nx_ - 1, static_cast<int64_t>((xy_[2 * i] - x0_) / cell_));
    const int64_t cy = std::min(ny_ - 1, static_cast<int64_t>((xy_[2 * i + 1] - y0_) / cell_));
    bucket[k] = cy * nx_ + cx;
    ++cell_start_[bucket[k] + 1];
  }
  for (size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  order_.resize(finite.size());
  std::vector<int64_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (size_t k = 0; k < finite.size(); ++k) order_[fill[bucket[k]]++] = finite[k];
}

int64_t PlaneIndex::nearest_one(float qx, float qy) const {
  if (nx_ == 0 || !std::isfinite(qx) || !std::isfinite(qy)) return -1;
  auto clamp_cell = [](double t, int64_t n) {
    return static_cast<int64_t>(std::min<double>(n - 1, std::max(0.0, std::floor(t))));
  };
  const int64_t ci = clamp_cell((qx - x0_) / cell_, nx_), cj = clamp_cell((qy - y0_) / cell_, ny_);
  double best_d2 = std::numeric_limits<double>::infinity();
  int64_t best = -1;
  auto visit = [&](int64_t i, int64_t j) {
    if (i < 0 || j < 0 || i >= nx_ || j >= ny_) return;
    const int64_t c = j * nx_ + i;
    for (int64_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const int64_t p = order_[k];
      const double dx = xy_[2 * p] - double(qx), dy = xy_[2 * p + 1] - double(qy);
      const double d2 = dx * dx + dy * dy;
      if (d2 < best_d2 || (d2 == best_d2 && p < best)) best_d2 = d2, best = p;
    }
  };
  constexpr double kNone = std::numeric_limits<double>::infinity();
  for (int64_t r = 0;; ++r) {
    for (int64_t i = ci - r; i <= ci + r; ++i) {
      visit(i, cj - r);
      if (r > 0) visit(i, cj + r);
    }
    for (int64_t j = cj - r + 1; j <= cj + r - 1; ++j) {
      visit(ci - r, j);
      visit(ci + r, j);
    }
    // Every point not yet seen lies beyond one of the searched square's sides inside the grid.
    const double left = ci - r > 0 ? qx - (x0_ + double(ci - r) * cell_) : kNone;
    const double right = ci + r < nx_ - 1 ? x0_ + double(ci + r + 1) * cell_ - qx : kNone;
    const double below = cj - r > 0 ? qy - (y0_ + double(cj - r) * cell_) : kNone;
    const double above = cj + r < ny_ - 1 ? y0_ + double(cj + r + 1) * cell_ - qy : kNone;
    const double bound = std::min(std::min(left, right), std::min(below, above));
    if (bound == kNone || (best >= 0 && best_d2 <= bound * bound)) return best;
  }
}

at::Tensor PlaneIndex::nearest(const at::Tensor& queries) const {
  const at::Tensor q = queries.detach().to(at::kCPU, at::kFloat).contiguous().view({-1, 2});
  const int64_t count = q.size(0);
  at::Tensor out = at::empty({count}, at::kLong);
  const float* qp = q.data_ptr<float>();
  int64_t* op = out.data_ptr<int64_t>();
  at::parallel_for(0, count, 256, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) op[i] = nearest_one(qp[2 * i], qp[2 * i + 1]);
  });
  return out;
}

}  // namespace dama::geometry

#include "dama/geometry/knn.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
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

#pragma once
// k-nearest-neighbour queries on a 3D point cloud (a nanoflann kd-tree), multi-threaded.
#include <ATen/core/Tensor.h>

#include <memory>
#include <utility>

namespace dama::geometry {

class PointIndex {
 public:
  // points: (N,3) float32 (copied; the index does not keep the tensor alive).
  explicit PointIndex(const at::Tensor& points);
  ~PointIndex();
  PointIndex(PointIndex&&) noexcept;
  PointIndex& operator=(PointIndex&&) noexcept;

  int64_t size() const;
  // The k nearest points of each query (queries: (Q,3)), nearest first:
  // indices (Q,k) int64 and squared distances (Q,k) float32. k is clamped to size().
  std::pair<at::Tensor, at::Tensor> knn(const at::Tensor& queries, int64_t k) const;
  // Index of the nearest point of each query: (Q) int64.
  at::Tensor nearest(const at::Tensor& queries) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dama::geometry

#pragma once
// Nearest-neighbour queries: k nearest on a 3D point cloud (a nanoflann kd-tree), and the exact
// nearest on a 2D point set through a uniform grid (built in linear time), both multi-threaded.
#include <ATen/core/Tensor.h>

#include <memory>
#include <utility>
#include <vector>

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

// Exact nearest neighbours among points in the plane, through a uniform grid of buckets: built
// in O(N) (a counting sort), for point sets rebuilt often, such as a mesh projected into a view
// at every optimisation step. A query searches rings of buckets around its own until no closer
// point can lie outside them. Of equally near points the lowest index is returned.
class PlaneIndex {
 public:
  // points: (N,2) float32 (copied). Non-finite points are never returned.
  explicit PlaneIndex(const at::Tensor& points);

  int64_t size() const { return static_cast<int64_t>(xy_.size() / 2); }
  // Index of the nearest point of each query (queries: (Q,2) float32): (Q) int64, −1 when the
  // index holds no finite point or the query is not finite.
  at::Tensor nearest(const at::Tensor& queries) const;

 private:
  int64_t nearest_one(float qx, float qy) const;

  std::vector<float> xy_;            // (N,2) row-major
  std::vector<int64_t> cell_start_;  // (cells + 1): bucket c holds order_[start[c], start[c+1])
  std::vector<int64_t> order_;       // point indices sorted by bucket
  double x0_ = 0, y0_ = 0, cell_ = 1;
  int64_t nx_ = 0, ny_ = 0;
};

}  // namespace dama::geometry

#include "dama/geometry/mesh_distance.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "dama/geometry/bvh.h"
#include "dama/geometry/trimesh.h"

namespace dama::geometry {

struct MeshDistance::Impl {
  TriangleBvh bvh;
  std::vector<Vec3> face_normal;
  std::vector<Vec3> vertex_pseudo;  // angle-weighted sums of face normals
  std::vector<Vec3> edge_pseudo;    // sums of the faces' normals on each edge
  std::vector<std::array<int64_t, 3>> face_edges;

  Vec3 pseudo_normal(int64_t face, int feature) const {
    if (feature == 0) return face_normal[face];
    if (feature <= 3) return edge_pseudo[face_edges[face][feature - 1]];
    return vertex_pseudo[bvh.faces()[face][feature - 4]];
  }
};

namespace {

double corner_angle(Vec3 at, Vec3 b, Vec3 c) {
  const Vec3 u = normalized(b - at), v = normalized(c - at);
  return std::acos(std::clamp(dot(u, v), -1.0, 1.0));
}

at::Tensor as_double_points(const at::Tensor& t) {
  return t.detach().to(at::kCPU, at::kDouble).contiguous().view({-1, 3});
}

at::ScalarType output_type(const at::Tensor& queries) {
  return queries.scalar_type() == at::kDouble ? at::kDouble : at::kFloat;
}

}  // namespace

MeshDistance::MeshDistance(const at::Tensor& vertices, const at::Tensor& faces_in)
    : impl_(std::make_unique<Impl>()) {
  const at::Tensor v = as_double_points(vertices);
  const at::Tensor f = faces_in.detach().to(at::kCPU, at::kLong).contiguous().view({-1, 3});
  const int64_t V = v.size(0), F = f.size(0);
  std::vector<Vec3> verts(V);
  const double* vp = v.data_ptr<double>();
  for (int64_t i = 0; i < V; ++i) verts[i] = {vp[3 * i], vp[3 * i + 1], vp[3 * i + 2]};
  std::vector<std::array<int64_t, 3>> tris(F);
  const int64_t* fp = f.data_ptr<int64_t>();
  for (int64_t i = 0; i < F; ++i) tris[i] = {fp[3 * i], fp[3 * i + 1], fp[3 * i + 2]};

  const EdgeTopology topo = edge_topology(f);
  const int64_t* fe = topo.face_edges.data_ptr<int64_t>();
  impl_->face_normal.resize(F);
  impl_->vertex_pseudo.assign(V, Vec3{});
  impl_->edge_pseudo.assign(topo.edges.size(0), Vec3{});
  impl_->face_edges.resize(F);
  for (int64_t i = 0; i < F; ++i) {
    const Vec3 a = verts[tris[i][0]], b = verts[tris[i][1]], c = verts[tris[i][2]];
    const Vec3 n = normalized(cross(b - a, c - a));
    impl_->face_normal[i] = n;
    const double angles[3] = {corner_angle(a, b, c), corner_angle(b, c, a), corner_angle(c, a, b)};
    for (int k = 0; k < 3; ++k) {
      Vec3& vpn = impl_->vertex_pseudo[tris[i][k]];
      vpn = vpn + angles[k] * n;
      impl_->face_edges[i][k] = fe[3 * i + k];
      Vec3& epn = impl_->edge_pseudo[fe[3 * i + k]];
      epn = epn + n;
    }
  }
  impl_->bvh = TriangleBvh(std::move(verts), std::move(tris));
}

MeshDistance::~MeshDistance() = default;
MeshDistance::MeshDistance(MeshDistance&&) noexcept = default;
MeshDistance& MeshDistance::operator=(MeshDistance&&) noexcept = default;

ClosestPoints MeshDistance::closest_points(const at::Tensor& queries) const {
  const at::Tensor q = as_double_points(queries);
  const int64_t Q = q.size(0);
  at::Tensor points = at::empty({Q, 3}, at::kDouble), bary = at::empty({Q, 3}, at::kDouble);
  at::Tensor dist = at::empty({Q}, at::kDouble), faces = at::empty({Q}, at::kLong);
  const double* qp = q.data_ptr<double>();
  double *pp = points.data_ptr<double>(), *bp = bary.data_ptr<double>();
  double* dp = dist.data_ptr<double>();
  int64_t* fp = faces.data_ptr<int64_t>();
  at::parallel_for(0, Q, 256, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const auto hit = impl_->bvh.closest({qp[3 * i], qp[3 * i + 1], qp[3 * i + 2]});
      pp[3 * i] = hit.where.point.x;
      pp[3 * i + 1] = hit.where.point.y;
      pp[3 * i + 2] = hit.where.point.z;
      for (int k = 0; k < 3; ++k) bp[3 * i + k] = hit.where.bary[k];
      dp[i] = std::sqrt(hit.distance_sq);
      fp[i] = hit.face;
    }
  });
  const auto type = output_type(queries);
  return {points.to(type), faces, bary.to(type), dist.to(type)};
}

at::Tensor MeshDistance::distance(const at::Tensor& queries) const {
  return closest_points(queries).distances;
}

at::Tensor MeshDistance::signed_distance(const at::Tensor& queries) const {
  const at::Tensor q = as_double_points(queries);
  const int64_t Q = q.size(0);
  at::Tensor out = at::empty({Q}, at::kDouble);
  const double* qp = q.data_ptr<double>();
  double* op = out.data_ptr<double>();
  at::parallel_for(0, Q, 256, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const Vec3 p{qp[3 * i], qp[3 * i + 1], qp[3 * i + 2]};
      const auto hit = impl_->bvh.closest(p);
      const double d = std::sqrt(hit.distance_sq);
      const Vec3 n = impl_->pseudo_normal(hit.face, hit.where.feature);
      op[i] = dot(p - hit.where.point, n) < 0 ? -d : d;
    }
  });
  return out.to(output_type(queries));
}

at::Tensor MeshDistance::ray_hits(const at::Tensor& origins, const at::Tensor& directions,
                                  double t_max) const {
  const at::Tensor o = as_double_points(origins), d = as_double_points(directions);
  const int64_t Q = o.size(0);
  at::Tensor out = at::empty({Q}, at::kDouble);
  const double *op = o.data_ptr<double>(), *dp = d.data_ptr<double>();
  double* tp = out.data_ptr<double>();
  at::parallel_for(0, Q, 256, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const auto hit = impl_->bvh.first_hit({op[3 * i], op[3 * i + 1], op[3 * i + 2]},
                                            {dp[3 * i], dp[3 * i + 1], dp[3 * i + 2]}, t_max);
      tp[i] = hit.face < 0 ? std::nan("") : std::sqrt(hit.distance_sq);
    }
  });
  return out.to(output_type(origins));
}

}  // namespace dama::geometry

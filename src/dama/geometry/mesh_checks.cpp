#include "dama/geometry/mesh_checks.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <numeric>
#include <sstream>
#include <vector>

#include "dama/geometry/bvh.h"
#include "dama/geometry/trimesh.h"

namespace dama::geometry {
namespace {

constexpr double kRadToDeg = 57.29577951308232;

struct PlainMesh {
  std::vector<Vec3> v;
  std::vector<std::array<int64_t, 3>> f;
};

PlainMesh to_plain(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor vd = vertices.detach().to(at::kCPU, at::kDouble).contiguous().view({-1, 3});
  const at::Tensor fl = faces.detach().to(at::kCPU, at::kLong).contiguous().view({-1, 3});
  PlainMesh m;
  m.v.resize(vd.size(0));
  m.f.resize(fl.size(0));
  const double* vp = vd.data_ptr<double>();
  const int64_t* fp = fl.data_ptr<int64_t>();
  for (size_t i = 0; i < m.v.size(); ++i) m.v[i] = {vp[3 * i], vp[3 * i + 1], vp[3 * i + 2]};
  for (size_t i = 0; i < m.f.size(); ++i) m.f[i] = {fp[3 * i], fp[3 * i + 1], fp[3 * i + 2]};
  return m;
}

int find_root(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

// Number of fans around vertex v: components of its link graph (edges b–c of its faces).
int count_fans(int64_t v, const std::vector<int64_t>& faces_of_v,
               const std::vector<std::array<int64_t, 3>>& f) {
  std::vector<int64_t> link;
  std::vector<std::pair<int64_t, int64_t>> link_edges;
  for (int64_t fi : faces_of_v) {
    const auto& t = f[fi];
    const int k = t[0] == v ? 0 : t[1] == v ? 1 : 2;
    const int64_t b = t[(k + 1) % 3], c = t[(k + 2) % 3];
    link.push_back(b);
    link.push_back(c);
    link_edges.push_back({b, c});
  }
  std::sort(link.begin(), link.end());
  link.erase(std::unique(link.begin(), link.end()), link.end());
  std::vector<int> parent(link.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto id = [&](int64_t x) {
    return static_cast<int>(std::lower_bound(link.begin(), link.end(), x) - link.begin());
  };
  int comps = static_cast<int>(link.size());
  for (const auto& e : link_edges) {
    const int a = find_root(parent, id(e.first)), b = find_root(parent, id(e.second));
    if (a != b) {
      parent[a] = b;
      --comps;
    }
  }
  return comps;
}

double orient(Vec3 a, Vec3 b, Vec3 c, Vec3 d) {
  return dot(b - a, cross(c - a, d - a));
}

int sign_of(double x) {
  return (x > 0) - (x < 0);
}

// Segment pq crosses the interior of triangle abc (strictly; touching does not count).
bool segment_crosses_triangle(Vec3 p, Vec3 q, Vec3 a, Vec3 b, Vec3 c) {
  const int sp = sign_of(orient(a, b, c, p)), sq = sign_of(orient(a, b, c, q));
  if (sp == 0 || sq == 0 || sp == sq) return false;
  const int s1 = sign_of(orient(p, q, a, b));
  const int s2 = sign_of(orient(p, q, b, c));
  const int s3 = sign_of(orient(p, q, c, a));
  return s1 != 0 && s1 == s2 && s2 == s3;
}

bool faces_intersect(const PlainMesh& m, int64_t i, int64_t j) {
  const auto& A = m.f[i];
  const auto& B = m.f[j];
  int shared = 0;
  int a_shared[3] = {0, 0, 0}, b_shared[3] = {0, 0, 0};
  for (int x = 0; x < 3; ++x) {
    for (int y = 0; y < 3; ++y) {
      if (A[x] == B[y]) {
        ++shared;
        a_shared[x] = 1;
        b_shared[y] = 1;
      }
    }
  }
  const Vec3 a[3] = {m.v[A[0]], m.v[A[1]], m.v[A[2]]};
  const Vec3 b[3] = {m.v[B[0]], m.v[B[1]], m.v[B[2]]};
  if (shared == 3) return true;  // duplicated face
  if (shared == 2) {
    const Vec3 na = normalized(cross(a[1] - a[0], a[2] - a[0]));
    const Vec3 nb = normalized(cross(b[1] - b[0], b[2] - b[0]));
    return dot(na, nb) < -1.0 + 1e-12;  // folded flat onto each other
  }
  if (shared == 1) {
    // The side of each face opposite the shared vertex must not cross the other face.
    int ka = 0, kb = 0;
    while (!a_shared[ka]) ++ka;
    while (!b_shared[kb]) ++kb;
    return segment_crosses_triangle(a[(ka + 1) % 3], a[(ka + 2) % 3], b[0], b[1], b[2]) ||
           segment_crosses_triangle(b[(kb + 1) % 3], b[(kb + 2) % 3], a[0], a[1], a[2]);
  }
  for (int k = 0; k < 3; ++k) {
    if (segment_crosses_triangle(a[k], a[(k + 1) % 3], b[0], b[1], b[2])) return true;
    if (segment_crosses_triangle(b[k], b[(k + 1) % 3], a[0], a[1], a[2])) return true;
  }
  return false;
}

}  // namespace

std::string TopologyReport::summary() const {
  std::ostringstream s;
  s << num_vertices << " vertices, " << num_faces << " faces, " << num_edges << " edges; "
    << boundary_edges << " boundary edges, " << non_manifold_edges << " non-manifold edges, "
    << inconsistent_edges << " inconsistently oriented edges, " << non_manifold_vertices
    << " non-manifold vertices, " << degenerate_faces << " degenerate faces, " << components
    << " components, Euler characteristic " << euler_characteristic;
  return s.str();
}

TopologyReport check_topology(const at::Tensor& vertices, const at::Tensor& faces) {
  const PlainMesh m = to_plain(vertices, faces);
  TopologyReport r;
  r.num_vertices = static_cast<int64_t>(m.v.size());
  r.num_faces = static_cast<int64_t>(m.f.size());
  const EdgeTopology topo = edge_topology(faces.to(at::kLong));
  r.num_edges = topo.edges.size(0);
  const int64_t* count = topo.edge_face_count.data_ptr<int64_t>();
  const int64_t* fe = topo.face_edges.data_ptr<int64_t>();
  const int64_t* ev = topo.edges.data_ptr<int64_t>();
  // Direction balance: +1 when a face runs an edge from its smaller to its larger vertex.
  std::vector<int> balance(r.num_edges, 0);
  for (int64_t i = 0; i < r.num_faces; ++i) {
    for (int k = 0; k < 3; ++k) {
      const int64_t e = fe[3 * i + k];
      balance[e] += m.f[i][k] == ev[2 * e] ? 1 : -1;
    }
  }
  for (int64_t e = 0; e < r.num_edges; ++e) {
    if (count[e] == 1) ++r.boundary_edges;
    if (count[e] > 2) ++r.non_manifold_edges;
    if (count[e] == 2 && balance[e] != 0) ++r.inconsistent_edges;
  }
  std::vector<std::vector<int64_t>> faces_of(m.v.size());
  for (int64_t i = 0; i < r.num_faces; ++i) {
    const auto& t = m.f[i];
    const double area2 = norm(cross(m.v[t[1]] - m.v[t[0]], m.v[t[2]] - m.v[t[0]]));
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || !(area2 > 0)) ++r.degenerate_faces;
    for (int k = 0; k < 3; ++k) {
      if (k == 0 || t[k] != t[k - 1]) faces_of[t[k]].push_back(i);
    }
  }
  int64_t referenced = 0;
  for (size_t v = 0; v < m.v.size(); ++v) {
    if (faces_of[v].empty()) {
      ++r.unreferenced_vertices;
      continue;
    }
    ++referenced;
    if (count_fans(static_cast<int64_t>(v), faces_of[v], m.f) > 1) ++r.non_manifold_vertices;
  }
  r.components = face_components(face_adjacency(faces.to(at::kLong))).count;
  r.euler_characteristic = referenced - r.num_edges + r.num_faces;
  return r;
}

at::Tensor face_min_angles(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v = vertices.detach().to(at::kDouble);
  const at::Tensor p[3] = {v.index_select(0, faces.select(1, 0)),
                           v.index_select(0, faces.select(1, 1)),
                           v.index_select(0, faces.select(1, 2))};
  std::vector<at::Tensor> angles;
  for (int k = 0; k < 3; ++k) {
    const at::Tensor u = p[(k + 1) % 3] - p[k], w = p[(k + 2) % 3] - p[k];
    angles.push_back(at::atan2(at::cross(u, w, -1).norm(2, -1), (u * w).sum(-1)));
  }
  return std::get<0>(at::stack(angles, 1).min(1)).mul(kRadToDeg).to(at::kFloat);
}

std::string TriangleQuality::summary() const {
  std::ostringstream s;
  s.precision(4);
  s << "min angle " << min_angle_deg << " deg, 1st percentile " << p01_min_angle_deg
    << " deg, mean of minima " << mean_min_angle_deg << " deg, " << 100.0 * fraction_min_angle_ge_15
    << " % of faces >= 15 deg; edges " << min_edge << " / " << mean_edge << " / " << max_edge
    << " m (min/mean/max)";
  return s.str();
}

TriangleQuality triangle_quality(const at::Tensor& vertices, const at::Tensor& faces) {
  TriangleQuality q;
  const at::Tensor a = face_min_angles(vertices, faces).to(at::kDouble);
  if (a.numel() == 0) return q;
  const at::Tensor sorted = std::get<0>(a.sort());
  q.min_angle_deg = sorted[0].item<double>();
  q.p01_min_angle_deg = sorted[static_cast<int64_t>(0.01 * (a.numel() - 1))].item<double>();
  q.mean_min_angle_deg = a.mean().item<double>();
  q.fraction_min_angle_ge_15 = (a >= 15.0).to(at::kDouble).mean().item<double>();
  const EdgeTopology topo = edge_topology(faces.to(at::kLong));
  const at::Tensor v = vertices.detach().to(at::kDouble);
  const at::Tensor len =
      (v.index_select(0, topo.edges.select(1, 0)) - v.index_select(0, topo.edges.select(1, 1)))
          .norm(2, -1);
  q.min_edge = len.min().item<double>();
  q.mean_edge = len.mean().item<double>();
  q.max_edge = len.max().item<double>();
  return q;
}

SelfIntersections find_self_intersections(const at::Tensor& vertices, const at::Tensor& faces,
                                          int64_t max_pairs) {
  PlainMesh m = to_plain(vertices, faces);
  const int64_t F = static_cast<int64_t>(m.f.size());
  const TriangleBvh bvh(m.v, m.f);
  std::atomic<int64_t> count{0};
  std::mutex mutex;
  std::vector<int64_t> pairs;
  at::parallel_for(0, F, 512, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      bvh.for_each_overlap(bvh.face_box(i), [&](int64_t j) {
        if (j <= i || !faces_intersect(m, i, j)) return;
        const int64_t n = count++;
        if (n < max_pairs) {
          std::lock_guard<std::mutex> lock(mutex);
          pairs.push_back(i);
          pairs.push_back(j);
        }
      });
    }
  });
  SelfIntersections out;
  out.count = count.load();
  out.pairs = at::tensor(pairs, at::kLong).view({-1, 2}).clone();
  if (out.pairs.size(0) > 1) {  // deterministic order regardless of threads
    const at::Tensor key = out.pairs.select(1, 0) * F + out.pairs.select(1, 1);
    out.pairs = out.pairs.index_select(0, std::get<1>(key.sort()));
  }
  return out;
}

}  // namespace dama::geometry

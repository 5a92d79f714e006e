#include "dama/model/min_offset.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "dama/core/error.h"
#include "dama/geometry/vec.h"

namespace dama::model {
namespace {

using geometry::Vec3;

Vec3 load(const float* p, std::int64_t i) {
  return {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
}

// Coarse face centres and unit normals, as the penetration metric sees them.
struct CoarsePlanes {
  std::vector<Vec3> centre, normal;
};

CoarsePlanes coarse_planes(const at::Tensor& verts, const at::Tensor& faces) {
  const float* v = verts.data_ptr<float>();
  const std::int64_t* f = faces.data_ptr<std::int64_t>();
  const std::int64_t nf = faces.size(0);
  CoarsePlanes p;
  p.centre.resize(nf);
  p.normal.resize(nf);
  for (std::int64_t i = 0; i < nf; ++i) {
    const Vec3 a = load(v, f[3 * i]), b = load(v, f[3 * i + 1]), c = load(v, f[3 * i + 2]);
    p.centre[i] = (1.0 / 3.0) * (a + b + c);
    p.normal[i] = geometry::normalized(cross(b - a, c - a));
  }
  return p;
}

// Smallest δ ≥ 0 with d(p + δ n) ≥ margin under the nearest-candidate-centre metric.
double required_offset(Vec3 p, Vec3 n, const CoarsePlanes& planes, const std::int64_t* cand,
                       std::int64_t count, double margin) {
  double delta = 0;
  for (int iter = 0; iter < 16; ++iter) {
    const Vec3 mu = p + delta * n;
    std::int64_t best = cand[0];
    double best_d2 = 1e300;
    for (std::int64_t i = 0; i < count; ++i) {
      const Vec3 d = mu - planes.centre[cand[i]];
      const double d2 = dot(d, d);
      if (d2 < best_d2) {
        best_d2 = d2;
        best = cand[i];
      }
    }
    const double signed_distance = dot(mu - planes.centre[best], planes.normal[best]);
    if (signed_distance >= margin) return delta;
    const double rate = dot(n, planes.normal[best]);
    // Moving along n raises the distance at `rate` per metre; step past the margin (with 1 %
    // slack), or by a fixed amount when n barely climbs that plane.
    delta += rate > 0.05 ? 1.01 * (margin - signed_distance) / rate + 1e-7 : 5e-4;
  }
  return delta;
}

// A point of the face in barycentric coordinates.
struct Bary {
  double b[3];
};

// Sutherland–Hodgman: keeps the part of `poly` where the affine function f(b) = Σ b_k f_k ≤ 0.
void clip(std::vector<Bary>& poly, const double f[3], std::vector<Bary>& scratch) {
  scratch.clear();
  auto value = [&](const Bary& q) { return q.b[0] * f[0] + q.b[1] * f[1] + q.b[2] * f[2]; };
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Bary& a = poly[i];
    const Bary& c = poly[(i + 1) % poly.size()];
    const double fa = value(a), fc = value(c);
    if (fa <= 0) scratch.push_back(a);
    if ((fa < 0 && fc > 0) || (fa > 0 && fc < 0)) {
      const double t = fa / (fa - fc);
      scratch.push_back({{a.b[0] + t * (c.b[0] - a.b[0]), a.b[1] + t * (c.b[1] - a.b[1]),
                          a.b[2] + t * (c.b[2] - a.b[2])}});
    }
  }
  poly.swap(scratch);
}

// The critical points of the metric on a face: the vertices of each candidate's nearest-centre
// cell clipped to the triangle (the signed distance to one plane is affine in the point, so its
// minimum over a cell lies at a cell vertex), plus fixed samples. Returns the largest δ they need.
double face_requirement(const Vec3 corner[3], const Vec3 normal[3], const CoarsePlanes& planes,
                        const std::int64_t* cand, std::int64_t count, double margin) {
  // Candidates that can be nearest somewhere on the face: centre within R + r of the centroid,
  // R bounding the nearest-centre distance over the face, r the face's circumradius about its
  // centroid.
  const Vec3 centroid = (1.0 / 3.0) * (corner[0] + corner[1] + corner[2]);
  double r = 0;
  for (int k = 0; k < 3; ++k) r = std::max(r, norm(corner[k] - centroid));
  double R = 1e300;
  for (std::int64_t i = 0; i < count; ++i) {
    double worst = 0;
    for (int k = 0; k < 3; ++k) worst = std::max(worst, norm(corner[k] - planes.centre[cand[i]]));
    R = std::min(R, worst);
  }
  std::vector<std::int64_t> near;
  for (std::int64_t i = 0; i < count; ++i) {
    if (norm(planes.centre[cand[i]] - centroid) <= R + r + 1e-9) near.push_back(cand[i]);
  }
  auto point = [&](const Bary& q) {
    return q.b[0] * corner[0] + q.b[1] * corner[1] + q.b[2] * corner[2];
  };
  auto interpolated_normal = [&](const Bary& q) {
    return geometry::normalized(q.b[0] * normal[0] + q.b[1] * normal[1] + q.b[2] * normal[2]);
  };
  double worst = 0;
  std::vector<Bary> poly, scratch;
  for (std::int64_t k : near) {
    poly = {{{1, 0, 0}}, {{0, 1, 0}}, {{0, 0, 1}}};
    const Vec3 ck = planes.centre[k];
    for (std::int64_t j : near) {
      if (j == k || poly.empty()) continue;
      // |p − c_k|² ≤ |p − c_j|²  ⟺  2 p·(c_j − c_k) − (|c_j|² − |c_k|²) ≤ 0.
      const Vec3 cj = planes.centre[j];
      const Vec3 dir = 2.0 * (cj - ck);
      const double off = dot(cj, cj) - dot(ck, ck);
      const double f[3] = {dot(dir, corner[0]) - off, dot(dir, corner[1]) - off,
                           dot(dir, corner[2]) - off};
      clip(poly, f, scratch);
    }
    for (const Bary& q : poly) {
      const Vec3 p = point(q), n = interpolated_normal(q);
      worst = std::max(worst, required_offset(p, n, planes, near.data(),
                                              static_cast<std::int64_t>(near.size()), margin));
      // The cell owner's plane itself, in case the nearest centre at p was decided by a tie.
      const double rate = dot(n, planes.normal[k]);
      const double d = dot(p - ck, planes.normal[k]);
      if (rate > 0.05 && d < margin) worst = std::max(worst, 1.01 * (margin - d) / rate);
    }
  }
  return worst;
}

}  // namespace

OffsetBoundTopology make_offset_bound_topology(const at::Tensor& coarse_faces,
                                               const at::Tensor& fine_faces,
                                               const at::Tensor& fine_to_coarse) {
  require(fine_to_coarse.size(0) == fine_faces.size(0), "min_offsets",
          "fine_to_coarse must have one entry per fine face");
  OffsetBoundTopology t;
  t.coarse_faces = coarse_faces.to(at::kLong).contiguous();
  t.fine_faces = fine_faces.to(at::kLong).contiguous();
  t.fine_to_coarse = fine_to_coarse.to(at::kLong).contiguous();
  const std::int64_t nf = t.coarse_faces.size(0);
  const std::int64_t* f = t.coarse_faces.data_ptr<std::int64_t>();
  const std::int64_t nv = nf > 0 ? t.coarse_faces.max().item<std::int64_t>() + 1 : 0;
  std::vector<std::vector<std::int64_t>> vertex_faces(nv);
  for (std::int64_t i = 0; i < nf; ++i) {
    for (int k = 0; k < 3; ++k) vertex_faces[f[3 * i + k]].push_back(i);
  }
  auto one_ring = [&](std::int64_t face, std::vector<std::int64_t>& out) {
    for (int k = 0; k < 3; ++k) {
      const auto& vf = vertex_faces[f[3 * face + k]];
      out.insert(out.end(), vf.begin(), vf.end());
    }
  };
  t.ring_offsets.push_back(0);
  std::vector<std::int64_t> ring1, ring2;
  for (std::int64_t i = 0; i < nf; ++i) {
    ring1.clear();
    ring2.clear();
    one_ring(i, ring1);
    std::sort(ring1.begin(), ring1.end());
    ring1.erase(std::unique(ring1.begin(), ring1.end()), ring1.end());
    for (std::int64_t j : ring1) one_ring(j, ring2);
    std::sort(ring2.begin(), ring2.end());
    ring2.erase(std::unique(ring2.begin(), ring2.end()), ring2.end());
    t.ring_faces.insert(t.ring_faces.end(), ring2.begin(), ring2.end());
    t.ring_offsets.push_back(static_cast<std::int64_t>(t.ring_faces.size()));
  }
  return t;
}

at::Tensor min_offsets(const OffsetBoundTopology& topo, const at::Tensor& fine_vertices,
                       const at::Tensor& fine_vertex_normals, const at::Tensor& coarse_vertices,
                       float margin) {
  // A loop over host memory: the inputs come to the CPU, the bounds go back to their device.
  const auto fv = fine_vertices.to(at::kCPU, at::kFloat).contiguous();
  const auto fn = fine_vertex_normals.to(at::kCPU, at::kFloat).contiguous();
  const CoarsePlanes planes =
      coarse_planes(coarse_vertices.to(at::kCPU, at::kFloat).contiguous(), topo.coarse_faces);
  const std::int64_t nf = topo.fine_faces.size(0);
  auto out = at::zeros({nf}, at::kFloat);
  float* result = out.data_ptr<float>();
  const float* v = fv.data_ptr<float>();
  const float* n = fn.data_ptr<float>();
  const std::int64_t* faces = topo.fine_faces.data_ptr<std::int64_t>();
  const std::int64_t* parent = topo.fine_to_coarse.data_ptr<std::int64_t>();
  at::parallel_for(0, nf, 256, [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t i = begin; i < end; ++i) {
      const std::int64_t c = parent[i];
      const std::int64_t* cand = topo.ring_faces.data() + topo.ring_offsets[c];
      const std::int64_t count = topo.ring_offsets[c + 1] - topo.ring_offsets[c];
      Vec3 corner[3], normal[3];
      for (int k = 0; k < 3; ++k) {
        corner[k] = load(v, faces[3 * i + k]);
        normal[k] = load(n, faces[3 * i + k]);
      }
      result[i] = static_cast<float>(face_requirement(corner, normal, planes, cand, count, margin));
    }
  });
  return out.to(fine_vertices.device());
}

}  // namespace dama::model

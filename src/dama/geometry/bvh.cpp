#include "dama/geometry/bvh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

namespace dama::geometry {

void Box3::grow(Vec3 p) {
  lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
  hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
}

void Box3::grow(const Box3& b) {
  grow(b.lo);
  grow(b.hi);
}

bool Box3::overlaps(const Box3& b) const {
  return lo.x <= b.hi.x && b.lo.x <= hi.x && lo.y <= b.hi.y && b.lo.y <= hi.y && lo.z <= b.hi.z &&
         b.lo.z <= hi.z;
}

double Box3::distance_sq(Vec3 p) const {
  const double dx = std::max({lo.x - p.x, 0.0, p.x - hi.x});
  const double dy = std::max({lo.y - p.y, 0.0, p.y - hi.y});
  const double dz = std::max({lo.z - p.z, 0.0, p.z - hi.z});
  return dx * dx + dy * dy + dz * dz;
}

namespace {

// Closest point on segment (a, b); t in [0, 1].
double segment_param(Vec3 p, Vec3 a, Vec3 b) {
  const Vec3 ab = b - a;
  const double l2 = dot(ab, ab);
  return l2 > 0 ? std::clamp(dot(p - a, ab) / l2, 0.0, 1.0) : 0.0;
}

TrianglePoint closest_on_degenerate(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
  const Vec3 v[3] = {a, b, c};
  TrianglePoint best;
  double best_d = 1e300;
  for (int k = 0; k < 3; ++k) {
    const Vec3 s = v[k], e = v[(k + 1) % 3];
    const double t = segment_param(p, s, e);
    const Vec3 q = s + t * (e - s);
    const double d = dot(p - q, p - q);
    if (d < best_d) {
      best_d = d;
      best.point = q;
      best.bary = {0, 0, 0};
      best.bary[k] = 1 - t;
      best.bary[(k + 1) % 3] = t;
      best.feature = t <= 0 ? 4 + k : t >= 1 ? 4 + (k + 1) % 3 : 1 + k;
    }
  }
  return best;
}

}  // namespace

TrianglePoint closest_point_on_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
  // Ericson, Real-Time Collision Detection §5.1.5 (Voronoi regions of the triangle).
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return {a, {1, 0, 0}, 4};
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return {b, {0, 1, 0}, 5};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {a + v * ab, {1 - v, v, 0}, 1};
  }
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return {c, {0, 0, 1}, 6};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {a + w * ac, {1 - w, 0, w}, 3};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {b + w * (c - b), {0, 1 - w, w}, 2};
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) return closest_on_degenerate(p, a, b, c);
  const double v = vb / sum, w = vc / sum;
  return {a + v * ab + w * ac, {1 - v - w, v, w}, 0};
}

TriangleBvh::TriangleBvh(std::vector<Vec3> vertices, std::vector<std::array<int64_t, 3>> faces)
    : vertices_(std::move(vertices)), faces_(std::move(faces)) {
  const int32_t F = static_cast<int32_t>(faces_.size());
  order_.resize(F);
  std::iota(order_.begin(), order_.end(), 0);
  std::vector<Vec3> centroids(F);
  for (int32_t f = 0; f < F; ++f) {
    const auto& t = faces_[f];
    centroids[f] = (1.0 / 3.0) * (vertices_[t[0]] + vertices_[t[1]] + vertices_[t[2]]);
  }
  if (F > 0) {
    nodes_.reserve(static_cast<size_t>(F));
    build(0, F, centroids);
  }
}

Box3 TriangleBvh::face_box(int64_t f) const {
  Box3 b;
  for (int k = 0; k < 3; ++k) b.grow(vertices_[faces_[f][k]]);
  return b;
}

int32_t TriangleBvh::build(int32_t start, int32_t count, std::vector<Vec3>& centroids) {
  const int32_t id = static_cast<int32_t>(nodes_.size());
  nodes_.emplace_back();
  Box3 box, cbox;
  for (int32_t i = start; i < start + count; ++i) {
    box.grow(face_box(order_[i]));
    cbox.grow(centroids[order_[i]]);
  }
  nodes_[id].box = box;
  if (count <= 4) {
    nodes_[id].start = start;
    nodes_[id].count = count;
    return id;
  }
  const Vec3 ext = cbox.hi - cbox.lo;
  const int axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : ext.y >= ext.z ? 1 : 2;
  auto key = [&](int32_t f) {
    const Vec3& c = centroids[f];
    return axis == 0 ? c.x : axis == 1 ? c.y : c.z;
  };
  const int32_t half = count / 2;
  std::nth_element(order_.begin() + start, order_.begin() + start + half,
                   order_.begin() + start + count,
                   [&](int32_t a, int32_t b) { return key(a) < key(b); });
  const int32_t left = build(start, half, centroids);
  const int32_t right = build(start + half, count - half, centroids);
  nodes_[id].left = left;
  nodes_[id].right = right;
  return id;
}

TriangleBvh::Hit TriangleBvh::closest(Vec3 p) const {
  Hit best;
  if (nodes_.empty()) return best;
  int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[stack[--top]];
    if (n.box.distance_sq(p) >= best.distance_sq) continue;
    if (n.count > 0) {
      for (int32_t i = n.start; i < n.start + n.count; ++i) {
        const auto& t = faces_[order_[i]];
        const TrianglePoint tp =
            closest_point_on_triangle(p, vertices_[t[0]], vertices_[t[1]], vertices_[t[2]]);
        const Vec3 d = p - tp.point;
        const double d2 = dot(d, d);
        if (d2 < best.distance_sq) {
          best.distance_sq = d2;
          best.face = order_[i];
          best.where = tp;
        }
      }
      continue;
    }
    const double dl = nodes_[n.left].box.distance_sq(p);
    const double dr = nodes_[n.right].box.distance_sq(p);
    // Push the farther child first so the nearer one is searched first.
    if (dl < dr) {
      if (dr < best.distance_sq) stack[top++] = n.right;
      if (dl < best.distance_sq) stack[top++] = n.left;
    } else {
      if (dl < best.distance_sq) stack[top++] = n.left;
      if (dr < best.distance_sq) stack[top++] = n.right;
    }
  }
  return best;
}

double ray_triangle(Vec3 origin, Vec3 direction, Vec3 a, Vec3 b, Vec3 c,
                    std::array<double, 3>* bary) {
  const Vec3 e1 = b - a, e2 = c - a;
  const Vec3 p = cross(direction, e2);
  const double det = dot(e1, p);
  if (std::abs(det) < 1e-300) return -1;
  const double inv = 1.0 / det;
  const Vec3 s = origin - a;
  const double u = dot(s, p) * inv;
  if (u < 0 || u > 1) return -1;
  const Vec3 q = cross(s, e1);
  const double v = dot(direction, q) * inv;
  if (v < 0 || u + v > 1) return -1;
  if (bary) *bary = {1 - u - v, u, v};
  return dot(e2, q) * inv;
}

namespace {

// Entry parameter of the ray into `box` (slab test) when it enters before t_max, else +inf.
double ray_box_entry(const Box3& box, Vec3 origin, Vec3 inv_dir, double t_max) {
  double t0 = 0, t1 = t_max;
  const double o[3] = {origin.x, origin.y, origin.z}, d[3] = {inv_dir.x, inv_dir.y, inv_dir.z};
  const double lo[3] = {box.lo.x, box.lo.y, box.lo.z}, hi[3] = {box.hi.x, box.hi.y, box.hi.z};
  for (int k = 0; k < 3; ++k) {
    double ta = (lo[k] - o[k]) * d[k], tb = (hi[k] - o[k]) * d[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0;
}

}  // namespace

TriangleBvh::Hit TriangleBvh::first_hit(Vec3 origin, Vec3 direction, double t_max) const {
  Hit best;
  if (nodes_.empty()) return best;
  const Vec3 inv{1.0 / direction.x, 1.0 / direction.y, 1.0 / direction.z};
  double best_t = t_max;
  int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[stack[--top]];
    if (ray_box_entry(n.box, origin, inv, best_t) > best_t) continue;
    if (n.count == 0) {
      stack[top++] = n.left;
      stack[top++] = n.right;
      continue;
    }
    for (int32_t i = n.start; i < n.start + n.count; ++i) {
      const auto& f = faces_[order_[i]];
      std::array<double, 3> bary{};
      const double t =
          ray_triangle(origin, direction, vertices_[f[0]], vertices_[f[1]], vertices_[f[2]], &bary);
      if (t > 0 && t <= best_t) {
        best_t = t;
        best.face = order_[i];
        best.distance_sq = t * t;
        best.where = {origin + t * direction, bary, 0};
      }
    }
  }
  return best;
}

}  // namespace dama::geometry

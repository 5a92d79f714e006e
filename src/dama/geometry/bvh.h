#pragma once
// A bounding-volume hierarchy over triangles (plain C++, double precision): closest-point
// queries and box-overlap enumeration. Thread-safe for concurrent queries once built.
#include <array>
#include <cstdint>
#include <vector>

#include "dama/geometry/vec.h"

namespace dama::geometry {

struct Box3 {
  Vec3 lo{1e300, 1e300, 1e300};
  Vec3 hi{-1e300, -1e300, -1e300};
  void grow(Vec3 p);
  void grow(const Box3& b);
  bool overlaps(const Box3& b) const;
  double distance_sq(Vec3 p) const;  // 0 inside
};

// Closest point on triangle (a, b, c) to p. feature: 0 interior; 1, 2, 3 the edges
// (a,b), (b,c), (c,a); 4, 5, 6 the vertices a, b, c. bary: weights of a, b, c.
struct TrianglePoint {
  Vec3 point;
  std::array<double, 3> bary{};
  int feature = 0;
};
TrianglePoint closest_point_on_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c);

// Ray parameter t of the intersection of origin + t·direction with triangle (a, b, c), either
// side, with its barycentrics in `bary`; a negative value when they do not meet.
double ray_triangle(Vec3 origin, Vec3 direction, Vec3 a, Vec3 b, Vec3 c,
                    std::array<double, 3>* bary = nullptr);

class TriangleBvh {
 public:
  TriangleBvh() = default;
  TriangleBvh(std::vector<Vec3> vertices, std::vector<std::array<int64_t, 3>> faces);

  struct Hit {
    int64_t face = -1;
    double distance_sq = 1e300;
    TrianglePoint where;
  };
  // Nearest triangle to p (ties: any of them).
  Hit closest(Vec3 p) const;
  // First triangle that the ray origin + t·direction meets for t in (0, t_max], either side
  // (Möller–Trumbore); Hit::distance_sq holds t², face −1 when none.
  Hit first_hit(Vec3 origin, Vec3 direction, double t_max) const;
  // Calls visit(face) for every triangle whose bounding box overlaps `box`.
  template <class Visit>
  void for_each_overlap(const Box3& box, Visit&& visit) const;

  const std::vector<Vec3>& vertices() const { return vertices_; }
  const std::vector<std::array<int64_t, 3>>& faces() const { return faces_; }
  Box3 face_box(int64_t f) const;

 private:
  struct Node {
    Box3 box;
    int32_t left = -1;  // inner node: children left, left + 1 ... see build()
    int32_t right = -1;
    int32_t start = 0;  // leaf: triangles order_[start, start + count)
    int32_t count = 0;
  };
  int32_t build(int32_t start, int32_t count, std::vector<Vec3>& centroids);

  std::vector<Vec3> vertices_;
  std::vector<std::array<int64_t, 3>> faces_;
  std::vector<int32_t> order_;
  std::vector<Node> nodes_;
};

template <class Visit>
void TriangleBvh::for_each_overlap(const Box3& box, Visit&& visit) const {
  if (nodes_.empty()) return;
  int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[stack[--top]];
    if (!n.box.overlaps(box)) continue;
    if (n.count > 0) {
      for (int32_t i = n.start; i < n.start + n.count; ++i) {
        if (face_box(order_[i]).overlaps(box)) visit(static_cast<int64_t>(order_[i]));
      }
    } else {
      stack[top++] = n.left;
      stack[top++] = n.right;
    }
  }
}

}  // namespace dama::geometry

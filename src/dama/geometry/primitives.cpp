#include "dama/geometry/primitives.h"

#include <ATen/ATen.h>

#include <cmath>
#include <map>
#include <utility>
#include <vector>

namespace dama::geometry {

TriMesh make_icosphere(int level, double radius, double cx, double cy, double cz) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<std::array<double, 3>> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                          {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                          {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<int64_t, 3>> f = {
      {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  auto unit = [](std::array<double, 3> p) {
    const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    return std::array<double, 3>{p[0] / n, p[1] / n, p[2] / n};
  };
  for (auto& p : v) p = unit(p);
  for (int l = 0; l < level; ++l) {
    std::map<std::pair<int64_t, int64_t>, int64_t> mid;
    auto midpoint = [&](int64_t a, int64_t b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const auto& p = v[a];
      const auto& q = v[b];
      v.push_back(unit({p[0] + q[0], p[1] + q[1], p[2] + q[2]}));
      const int64_t id = static_cast<int64_t>(v.size()) - 1;
      mid.emplace(key, id);
      return id;
    };
    std::vector<std::array<int64_t, 3>> next;
    for (const auto& tri : f) {
      const int64_t a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]),
                    c = midpoint(tri[2], tri[0]);
      next.push_back({tri[0], a, c});
      next.push_back({tri[1], b, a});
      next.push_back({tri[2], c, b});
      next.push_back({a, b, c});
    }
    f = std::move(next);
  }
  std::vector<float> vf;
  for (const auto& p : v) {
    vf.push_back(static_cast<float>(cx + radius * p[0]));
    vf.push_back(static_cast<float>(cy + radius * p[1]));
    vf.push_back(static_cast<float>(cz + radius * p[2]));
  }
  std::vector<int64_t> ff;
  for (const auto& tri : f) ff.insert(ff.end(), tri.begin(), tri.end());
  return {at::tensor(vf, at::kFloat).view({-1, 3}).clone(),
          at::tensor(ff, at::kLong).view({-1, 3}).clone()};
}

TriMesh make_box(double hx, double hy, double hz, int n) {
  std::map<std::array<int, 3>, int64_t> ids;  // lattice coordinates in 0..n
  std::vector<float> vf;
  std::vector<int64_t> ff;
  auto vertex = [&](std::array<int, 3> g) {
    auto it = ids.find(g);
    if (it != ids.end()) return it->second;
    vf.push_back(static_cast<float>(hx * (2.0 * g[0] / n - 1)));
    vf.push_back(static_cast<float>(hy * (2.0 * g[1] / n - 1)));
    vf.push_back(static_cast<float>(hz * (2.0 * g[2] / n - 1)));
    const int64_t id = static_cast<int64_t>(vf.size() / 3 - 1);
    ids.emplace(g, id);
    return id;
  };
  // For each axis and side, the two in-plane axes (u, w) are ordered so u × w points outwards.
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      int u = (axis + 1) % 3, w = (axis + 2) % 3;
      if (side == 0) std::swap(u, w);
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          std::array<int64_t, 4> q{};
          const int du[4] = {0, 1, 1, 0}, dw[4] = {0, 0, 1, 1};
          for (int k = 0; k < 4; ++k) {
            std::array<int, 3> g{};
            g[axis] = side * n;
            g[u] = i + du[k];
            g[w] = j + dw[k];
            q[k] = vertex(g);
          }
          ff.insert(ff.end(), {q[0], q[1], q[2], q[0], q[2], q[3]});
        }
      }
    }
  }
  return {at::tensor(vf, at::kFloat).view({-1, 3}).clone(),
          at::tensor(ff, at::kLong).view({-1, 3}).clone()};
}

TriMesh concatenate(const TriMesh& a, const TriMesh& b) {
  return {at::cat({a.vertices, b.vertices.to(a.vertices.scalar_type())}, 0),
          at::cat({a.faces, b.faces + a.num_vertices()}, 0)};
}

}  // namespace dama::geometry

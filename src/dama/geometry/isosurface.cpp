#include "dama/geometry/isosurface.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace dama::geometry {
namespace {

constexpr int kBlock = 8;
// Kuhn triangulation of the unit cube (corner index = x + 2y + 4z): the six monotone paths
// from corner 0 to corner 7. Neighbouring cubes split their shared faces identically.
constexpr int kTets[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7},
                             {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};

struct Grid {
  int64_t nx, ny, nz;
  Vec3 lo;
  double h;
  int64_t index(int64_t i, int64_t j, int64_t k) const { return (k * ny + j) * nx + i; }
  Vec3 point(int64_t i, int64_t j, int64_t k) const {
    return {lo.x + h * static_cast<double>(i), lo.y + h * static_cast<double>(j),
            lo.z + h * static_cast<double>(k)};
  }
};

int orient_sign(const int c[4][3]) {
  // det[b−a, c−a, d−a] for integer lattice corners (exact).
  const int u[3] = {c[1][0] - c[0][0], c[1][1] - c[0][1], c[1][2] - c[0][2]};
  const int v[3] = {c[2][0] - c[0][0], c[2][1] - c[0][1], c[2][2] - c[0][2]};
  const int w[3] = {c[3][0] - c[0][0], c[3][1] - c[0][1], c[3][2] - c[0][2]};
  const int det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
                  u[2] * (v[0] * w[1] - v[1] * w[0]);
  return det > 0 ? 1 : -1;
}

}  // namespace

PlainTriMesh extract_isosurface(const ImplicitBatch& f, const IsosurfaceOptions& o) {
  Grid g;
  g.h = o.spacing;
  g.lo = o.lo;
  g.nx = static_cast<int64_t>(std::ceil((o.hi.x - o.lo.x) / g.h)) + 1;
  g.ny = static_cast<int64_t>(std::ceil((o.hi.y - o.lo.y) / g.h)) + 1;
  g.nz = static_cast<int64_t>(std::ceil((o.hi.z - o.lo.z) / g.h)) + 1;
  const int64_t bx = (g.nx - 2) / kBlock + 1, by = (g.ny - 2) / kBlock + 1,
                bz = (g.nz - 2) / kBlock + 1;

  // 1. Which blocks may contain the surface (Lipschitz bound from the block centre).
  const int64_t nb = bx * by * bz;
  std::vector<double> centres(3 * nb), centre_values(nb);
  std::vector<double> radius(nb);
  for (int64_t b = 0; b < nb; ++b) {
    const int64_t I = b % bx, J = (b / bx) % by, K = b / (bx * by);
    const int64_t i0 = I * kBlock, j0 = J * kBlock, k0 = K * kBlock;
    const int64_t i1 = std::min(i0 + kBlock, g.nx - 1), j1 = std::min(j0 + kBlock, g.ny - 1),
                  k1 = std::min(k0 + kBlock, g.nz - 1);
    const Vec3 c = 0.5 * (g.point(i0, j0, k0) + g.point(i1, j1, k1));
    centres[3 * b] = c.x;
    centres[3 * b + 1] = c.y;
    centres[3 * b + 2] = c.z;
    radius[b] = 0.5 * g.h *
                std::sqrt(static_cast<double>((i1 - i0) * (i1 - i0) + (j1 - j0) * (j1 - j0) +
                                              (k1 - k0) * (k1 - k0)));
  }
  at::parallel_for(0, nb, 256, [&](int64_t begin, int64_t end) {
    f(centres.data() + 3 * begin, end - begin, centre_values.data() + begin);
  });
  std::vector<char> active(nb);
  for (int64_t b = 0; b < nb; ++b) {
    active[b] = std::abs(centre_values[b]) <= o.lipschitz * radius[b] + 0.5 * g.h;
  }

  // 2. Sample every grid point of an active block.
  const int64_t np = g.nx * g.ny * g.nz;
  std::vector<char> needed(np, 0);
  for (int64_t b = 0; b < nb; ++b) {
    if (!active[b]) continue;
    const int64_t I = b % bx, J = (b / bx) % by, K = b / (bx * by);
    for (int64_t k = K * kBlock; k <= std::min((K + 1) * kBlock, g.nz - 1); ++k) {
      for (int64_t j = J * kBlock; j <= std::min((J + 1) * kBlock, g.ny - 1); ++j) {
        for (int64_t i = I * kBlock; i <= std::min((I + 1) * kBlock, g.nx - 1); ++i) {
          needed[g.index(i, j, k)] = 1;
        }
      }
    }
  }
  std::vector<int64_t> points;
  for (int64_t p = 0; p < np; ++p) {
    if (needed[p]) points.push_back(p);
  }
  std::vector<float> value(np, 1.0f);
  const double eps = 1e-6 * g.h;
  at::parallel_for(0, static_cast<int64_t>(points.size()), 4096, [&](int64_t begin, int64_t end) {
    std::vector<double> xyz(3 * (end - begin)), out(end - begin);
    for (int64_t n = begin; n < end; ++n) {
      const int64_t p = points[n];
      const Vec3 q = g.point(p % g.nx, (p / g.nx) % g.ny, p / (g.nx * g.ny));
      xyz[3 * (n - begin)] = q.x;
      xyz[3 * (n - begin) + 1] = q.y;
      xyz[3 * (n - begin) + 2] = q.z;
    }
    f(xyz.data(), end - begin, out.data());
    for (int64_t n = begin; n < end; ++n) {
      double v = out[n - begin];
      if (std::abs(v) < eps) v = eps;  // keep the surface off the grid points
      value[points[n]] = static_cast<float>(v);
    }
  });

  // 3. Marching tetrahedra over the cells of active blocks, sharing edge vertices.
  PlainTriMesh mesh;
  std::unordered_map<uint64_t, int64_t> edge_vertex;
  auto vertex_on_edge = [&](int64_t pa, int64_t pb) {
    const uint64_t key = static_cast<uint64_t>(std::min(pa, pb)) * static_cast<uint64_t>(np) +
                         static_cast<uint64_t>(std::max(pa, pb));
    auto it = edge_vertex.find(key);
    if (it != edge_vertex.end()) return it->second;
    const double fa = value[pa], fb = value[pb];
    const Vec3 a = g.point(pa % g.nx, (pa / g.nx) % g.ny, pa / (g.nx * g.ny));
    const Vec3 b = g.point(pb % g.nx, (pb / g.nx) % g.ny, pb / (g.nx * g.ny));
    const double t = fa / (fa - fb);
    mesh.vertices.push_back(a + t * (b - a));
    const int64_t id = static_cast<int64_t>(mesh.vertices.size()) - 1;
    edge_vertex.emplace(key, id);
    return id;
  };
  for (int64_t b = 0; b < nb; ++b) {
    if (!active[b]) continue;
    const int64_t I = b % bx, J = (b / bx) % by, K = b / (bx * by);
    for (int64_t k = K * kBlock; k < std::min((K + 1) * kBlock, g.nz - 1); ++k) {
      for (int64_t j = J * kBlock; j < std::min((J + 1) * kBlock, g.ny - 1); ++j) {
        for (int64_t i = I * kBlock; i < std::min((I + 1) * kBlock, g.nx - 1); ++i) {
          int64_t corner[8];
          int inside_mask = 0;
          for (int c = 0; c < 8; ++c) {
            corner[c] = g.index(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
            if (value[corner[c]] < 0) inside_mask |= 1 << c;
          }
          if (inside_mask == 0 || inside_mask == 255) continue;
          for (const auto& tet : kTets) {
            int in[4], out[4], n_in = 0, n_out = 0;
            for (int c : tet) (value[corner[c]] < 0 ? in[n_in++] : out[n_out++]) = c;
            if (n_in == 0 || n_out == 0) continue;
            auto lattice = [](int c, int dst[3]) {
              dst[0] = c & 1;
              dst[1] = (c >> 1) & 1;
              dst[2] = (c >> 2) & 1;
            };
            if (n_in == 1 || n_in == 3) {
              // The lone vertex a and the other three: triangle on edges a–b, a–c, a–d.
              const bool lone_inside = n_in == 1;
              const int a = lone_inside ? in[0] : out[0];
              const int* rest = lone_inside ? out : in;
              int lc[4][3];
              lattice(a, lc[0]);
              for (int r = 0; r < 3; ++r) lattice(rest[r], lc[r + 1]);
              // orient(a,b,c,d) > 0: triangle (b,c,d) faces away from a.
              const bool away = orient_sign(lc) > 0;
              std::array<int64_t, 3> tri = {vertex_on_edge(corner[a], corner[rest[0]]),
                                            vertex_on_edge(corner[a], corner[rest[1]]),
                                            vertex_on_edge(corner[a], corner[rest[2]])};
              // Normals point from inside to outside.
              if (away != lone_inside) std::swap(tri[1], tri[2]);
              mesh.faces.push_back(tri);
            } else {
              // Inside a, b; outside c, d: quad (ac, ad, bd, bc) faces c, d when orient > 0.
              int lc[4][3];
              lattice(in[0], lc[0]);
              lattice(in[1], lc[1]);
              lattice(out[0], lc[2]);
              lattice(out[1], lc[3]);
              const int64_t ac = vertex_on_edge(corner[in[0]], corner[out[0]]);
              const int64_t ad = vertex_on_edge(corner[in[0]], corner[out[1]]);
              const int64_t bd = vertex_on_edge(corner[in[1]], corner[out[1]]);
              const int64_t bc = vertex_on_edge(corner[in[1]], corner[out[0]]);
              if (orient_sign(lc) > 0) {
                mesh.faces.push_back({ac, ad, bd});
                mesh.faces.push_back({ac, bd, bc});
              } else {
                mesh.faces.push_back({ac, bd, ad});
                mesh.faces.push_back({ac, bc, bd});
              }
            }
          }
        }
      }
    }
  }
  return mesh;
}

}  // namespace dama::geometry

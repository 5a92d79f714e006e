#include "dama/synth/layering.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <sstream>

#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/mesh_distance.h"

namespace dama::synth {
namespace {

using geometry::Vec3;

at::Tensor points_tensor(const std::vector<Vec3>& pts) {
  at::Tensor t = at::empty({static_cast<int64_t>(pts.size()), 3}, at::kDouble);
  double* p = t.data_ptr<double>();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    p[3 * i] = pts[i].x;
    p[3 * i + 1] = pts[i].y;
    p[3 * i + 2] = pts[i].z;
  }
  return t;
}

std::vector<double> to_vector(const at::Tensor& t) {
  const at::Tensor d = t.to(at::kDouble).contiguous();
  return std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + d.numel());
}

// Grows `value` (defined where `in`) by `rings` rings: a new vertex takes its neighbours' max.
void dilate_max(const BodyFrame& body, std::vector<float>& value, std::vector<std::uint8_t>& in,
                int rings) {
  for (int r = 0; r < rings; ++r) {
    std::vector<float> next = value;
    std::vector<std::uint8_t> next_in = in;
    for (int64_t v = 0; v < body.num_vertices; ++v) {
      if (in[v]) continue;
      for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k) {
        const int64_t u = body.adj[k];
        if (!in[u]) continue;
        next[v] = next_in[v] ? std::max(next[v], value[u]) : value[u];
        next_in[v] = 1;
      }
    }
    value.swap(next);
    in.swap(next_in);
  }
}

std::pair<Vec3, Vec3> bounds(const at::Tensor& points) {
  const at::Tensor p = points.to(at::kDouble);
  const at::Tensor lo = std::get<0>(p.min(0)), hi = std::get<0>(p.max(0));
  return {{lo[0].item<double>(), lo[1].item<double>(), lo[2].item<double>()},
          {hi[0].item<double>(), hi[1].item<double>(), hi[2].item<double>()}};
}

// Lower bound of the distance between any points of two boxes (0 when they overlap).
double box_separation(Vec3 alo, Vec3 ahi, Vec3 blo, Vec3 bhi) {
  const double dx = std::max({0.0, alo.x - bhi.x, blo.x - ahi.x});
  const double dy = std::max({0.0, alo.y - bhi.y, blo.y - ahi.y});
  const double dz = std::max({0.0, alo.z - bhi.z, blo.z - ahi.z});
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

void bridge_concavities(const BodyFrame& body, GarmentRegion& region, int iterations,
                        double max_raise) {
  const std::vector<float> start = region.offset;
  std::vector<float> d = region.offset, next = d;
  for (int it = 0; it < iterations; ++it) {
    for (int64_t v = 0; v < body.num_vertices; ++v) {
      if (!region.vertex_in[v]) continue;
      Vec3 mean{};
      int n = 0;
      for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k) {
        const int64_t u = body.adj[k];
        if (!region.vertex_in[u]) continue;
        mean = mean + body.posed[u] + static_cast<double>(d[u]) * body.normal[u];
        ++n;
      }
      if (n == 0) continue;
      const double spanned = geometry::dot((1.0 / n) * mean - body.posed[v], body.normal[v]);
      next[v] = std::max(d[v], static_cast<float>(std::min(spanned, start[v] + max_raise)));
    }
    d.swap(next);
    next = d;
  }
  region.offset = d;
}

void enforce_ordering(const BodyFrame& body, std::vector<GarmentRegion>& regions, double gap,
                      int rings, int bridge_iterations) {
  for (std::size_t j = 0; j < regions.size(); ++j) {
    for (std::size_t i = 0; i < j; ++i) {
      std::vector<float> inner = regions[i].offset;
      std::vector<std::uint8_t> in = regions[i].vertex_in;
      dilate_max(body, inner, in, rings);
      GarmentRegion& outer = regions[j];
      for (int64_t v = 0; v < body.num_vertices; ++v) {
        if (outer.vertex_in[v] && in[v]) {
          outer.offset[v] = std::max(outer.offset[v], inner[v] + static_cast<float>(gap));
        }
      }
    }
    bridge_concavities(body, regions[j], bridge_iterations, 0.03);
  }
}

std::vector<float> normal_clearance(const BodyFrame& body, const geometry::MeshDistance& distance,
                                    const std::vector<std::uint8_t>& needed, double max_length,
                                    double step) {
  // Marched at the vertices of the unrefined body; a refined vertex takes the smaller value of
  // its two parents (conservative). Parents of refined vertices are needed too.
  const int64_t coarse = body.refined.num_old_vertices;
  const at::Tensor parents = body.refined.vertex_parents.contiguous();
  const int64_t* par = parents.data_ptr<int64_t>();
  std::vector<std::uint8_t> march(static_cast<std::size_t>(body.num_vertices), 0);
  for (int64_t v = 0; v < body.num_vertices; ++v) {
    if (!needed[v]) continue;
    march[par[2 * v]] = march[par[2 * v + 1]] = 1;
  }
  std::vector<int64_t> active;
  for (int64_t v = 0; v < coarse; ++v) {
    if (march[v]) active.push_back(v);
  }
  std::vector<float> clearance(static_cast<std::size_t>(body.num_vertices), 0.f);
  for (int64_t v : active) clearance[v] = static_cast<float>(max_length);
  std::vector<double> last(active.size(), 0.0);
  for (double s = step; s <= max_length + 1e-9 && !active.empty(); s += step) {
    std::vector<Vec3> q(active.size());
    for (std::size_t i = 0; i < active.size(); ++i) {
      q[i] = body.posed[active[i]] + s * body.normal[active[i]];
    }
    const std::vector<double> d = to_vector(distance.distance(points_tensor(q)));
    std::vector<int64_t> still;
    std::vector<double> still_last;
    for (std::size_t i = 0; i < active.size(); ++i) {
      if (d[i] + 1e-5 < last[i]) {
        clearance[active[i]] = static_cast<float>(s - step);  // the ray turned towards the body
      } else {
        still.push_back(active[i]);
        still_last.push_back(d[i]);
      }
    }
    active.swap(still);
    last.swap(still_last);
  }
  for (int64_t v = coarse; v < body.num_vertices; ++v) {
    if (needed[v]) clearance[v] = std::min(clearance[par[2 * v]], clearance[par[2 * v + 1]]);
  }
  return clearance;
}

GarmentMesh build_garment_mesh(const BodyFrame& body, const geometry::MeshDistance& body_distance,
                               const GarmentRegion& region, const std::vector<float>& scale,
                               int projection_iterations) {
  GarmentMesh g;
  g.spec = region.spec;
  std::vector<int64_t> local(static_cast<std::size_t>(body.num_vertices), -1);
  for (int64_t v = 0; v < body.num_vertices; ++v) {
    if (!region.vertex_in[v]) continue;
    local[v] = static_cast<int64_t>(g.base_vertex.size());
    g.base_vertex.push_back(v);
  }
  const int64_t Vg = static_cast<int64_t>(g.base_vertex.size());
  std::vector<Vec3> p(static_cast<std::size_t>(Vg));
  g.offset.resize(static_cast<std::size_t>(Vg));
  for (int64_t i = 0; i < Vg; ++i) {
    const int64_t v = g.base_vertex[i];
    g.offset[i] = region.offset[v] * (scale.empty() ? 1.f : scale[v]);
    g.base_point.push_back(region.base_point(body, v));
    p[i] = g.base_point.back() + static_cast<double>(g.offset[i]) * region.base_normal(body, v);
  }
  // Projection onto the level sets: p ← c + d·(outward unit vector from the closest point c).
  for (int it = 0; it < projection_iterations; ++it) {
    const at::Tensor q = points_tensor(p);
    const geometry::ClosestPoints cp = body_distance.closest_points(q);
    const std::vector<double> sd = to_vector(body_distance.signed_distance(q));
    const std::vector<double> c = to_vector(cp.points);
    for (int64_t i = 0; i < Vg; ++i) {
      const Vec3 ci{c[3 * i], c[3 * i + 1], c[3 * i + 2]};
      Vec3 dir = p[i] - ci;
      const double len = geometry::norm(dir);
      if (len < 1e-7) {
        dir = region.base_normal(body, g.base_vertex[i]);
      } else {
        dir = (sd[i] < 0 ? -1.0 / len : 1.0 / len) * dir;
      }
      p[i] = ci + static_cast<double>(g.offset[i]) * dir;
    }
  }
  at::Tensor verts = at::empty({Vg, 3}, at::kFloat);
  float* pv = verts.data_ptr<float>();
  for (int64_t i = 0; i < Vg; ++i) {
    pv[3 * i] = static_cast<float>(p[i].x);
    pv[3 * i + 1] = static_cast<float>(p[i].y);
    pv[3 * i + 2] = static_cast<float>(p[i].z);
  }
  std::vector<int64_t> faces;
  for (int64_t f = 0; f < body.num_faces; ++f) {
    if (!region.face_in[f]) continue;
    g.base_face.push_back(f);
    for (int64_t k : body.faces[f]) faces.push_back(local[k]);
  }
  g.mesh.vertices = verts;
  g.mesh.faces = at::tensor(faces, at::kLong).view({-1, 3}).clone();
  return g;
}

geometry::TriMesh garment_shell(const BodyFrame& body, const GarmentMesh& garment) {
  const int64_t Vg = garment.mesh.num_vertices();
  const int64_t Fg = garment.mesh.num_faces();
  at::Tensor base = at::empty({Vg, 3}, at::kFloat);
  float* pb = base.data_ptr<float>();
  for (int64_t i = 0; i < Vg; ++i) {
    const Vec3 p = garment.base_point[i];
    pb[3 * i] = static_cast<float>(p.x);
    pb[3 * i + 1] = static_cast<float>(p.y);
    pb[3 * i + 2] = static_cast<float>(p.z);
  }
  const at::Tensor gf = garment.mesh.faces.contiguous();
  const int64_t* f = gf.data_ptr<int64_t>();
  std::vector<int64_t> out(f, f + 3 * Fg);
  for (int64_t i = 0; i < Fg; ++i) {  // the body patch, reversed
    out.push_back(Vg + f[3 * i]);
    out.push_back(Vg + f[3 * i + 2]);
    out.push_back(Vg + f[3 * i + 1]);
  }
  // Boundary edges: directed edges whose reverse is not in the garment.
  std::map<std::pair<int64_t, int64_t>, int> directed;
  for (int64_t i = 0; i < Fg; ++i) {
    for (int k = 0; k < 3; ++k) directed[{f[3 * i + k], f[3 * i + (k + 1) % 3]}] += 1;
  }
  for (const auto& [e, count] : directed) {
    const auto [a, b] = e;
    if (directed.count({b, a})) continue;
    // Wall quad under the edge a→b, oriented against the garment's and the base's use of it.
    const int64_t ag = a, bg = b, ab = Vg + a, bb = Vg + b;
    out.insert(out.end(), {bg, ag, ab, bg, ab, bb});
  }
  geometry::TriMesh shell;
  shell.vertices = at::cat({garment.mesh.vertices.to(at::kFloat), base}, 0);
  shell.faces = at::tensor(out, at::kLong).view({-1, 3}).clone();
  return shell;
}

bool LayeringCheck::ok() const {
  for (const auto& l : layers) {
    if (l.too_close > 0) return false;
  }
  for (const auto& p : pairs) {
    if (p.too_close > 0 || p.crossings > 0) return false;
  }
  return body_crossings == 0;
}

std::string LayeringCheck::summary() const {
  std::ostringstream out;
  out.precision(2);
  out << std::fixed;
  for (const auto& l : layers) {
    out << l.name << ": min distance to body " << l.min_body_distance * 1000 << " mm";
    if (l.too_close)
      out << " (" << l.too_close << " vertices closer than " << min_gap * 1000 << " mm)";
    if (l.self_crossings) out << ", " << l.self_crossings << " self-crossing triangle pairs";
    out << "; ";
  }
  for (const auto& p : pairs) {
    out << p.outer << " over " << p.inner << ": min " << p.min_distance * 1000 << " mm";
    if (p.too_close) out << " (" << p.too_close << " vertices too close)";
    if (p.crossings) out << " (" << p.crossings << " crossing triangle pairs)";
    out << "; ";
  }
  out << "garment triangles crossing the body: " << body_crossings;
  return out.str();
}

LayeringCheck check_layering(const BodyFrame& body, const geometry::MeshDistance& body_distance,
                             const at::Tensor& body_vertices, const at::Tensor& body_faces,
                             const std::vector<GarmentMesh>& garments, double min_gap) {
  LayeringCheck check;
  check.min_gap = min_gap;
  const std::size_t G = garments.size();
  check.bad.resize(G);
  for (std::size_t i = 0; i < G; ++i) {
    check.bad[i].assign(static_cast<std::size_t>(garments[i].mesh.num_vertices()), 0);
  }
  // (1) distance to the body.
  for (std::size_t i = 0; i < G; ++i) {
    const std::vector<double> sd =
        to_vector(body_distance.signed_distance(garments[i].mesh.vertices));
    LayeringCheck::Layer layer;
    layer.name = garment_kind_name(garments[i].spec.kind);
    layer.min_body_distance = sd.empty() ? 0 : *std::min_element(sd.begin(), sd.end());
    for (std::size_t k = 0; k < sd.size(); ++k) {
      if (sd[k] < min_gap) ++layer.too_close, check.bad[i][k] = 1;
    }
    check.layers.push_back(layer);
  }
  // (2) outer garments outside the inner garments' shells.
  std::vector<std::vector<LayeringCheck::Pair>> pair(G, std::vector<LayeringCheck::Pair>(G));
  for (std::size_t i = 0; i < G; ++i) {
    const geometry::TriMesh shell = garment_shell(body, garments[i]);
    const auto [shell_lo, shell_hi] = bounds(shell.vertices);
    std::unique_ptr<geometry::MeshDistance> shell_distance;
    for (std::size_t j = i + 1; j < G; ++j) {
      LayeringCheck::Pair& p = pair[i][j];
      p.inner = garment_kind_name(garments[i].spec.kind);
      p.outer = garment_kind_name(garments[j].spec.kind);
      // Boxes further apart than the gap: every vertex is clear, no distances needed.
      const auto [lo, hi] = bounds(garments[j].mesh.vertices);
      const double separation = box_separation(shell_lo, shell_hi, lo, hi);
      if (separation >= min_gap) {
        p.min_distance = separation;
        continue;
      }
      if (!shell_distance)
        shell_distance = std::make_unique<geometry::MeshDistance>(shell.vertices, shell.faces);
      const std::vector<double> sd =
          to_vector(shell_distance->signed_distance(garments[j].mesh.vertices));
      p.min_distance = sd.empty() ? 0 : *std::min_element(sd.begin(), sd.end());
      for (std::size_t k = 0; k < sd.size(); ++k) {
        if (sd[k] < min_gap) ++p.too_close, check.bad[j][k] = 1;
      }
    }
  }
  // (3) crossing triangles among the body and all garments.
  std::vector<at::Tensor> verts = {body_vertices.to(at::kFloat)};
  std::vector<at::Tensor> faces = {body_faces.to(at::kLong)};
  std::vector<int64_t> face_start = {0}, vert_start = {0};
  int64_t nv = body_vertices.size(0), nf = body_faces.size(0);
  for (const auto& g : garments) {
    face_start.push_back(nf);
    vert_start.push_back(nv);
    verts.push_back(g.mesh.vertices.to(at::kFloat));
    faces.push_back(g.mesh.faces + nv);
    nv += g.mesh.num_vertices();
    nf += g.mesh.num_faces();
  }
  face_start.push_back(nf);
  const at::Tensor all_faces = at::cat(faces, 0).contiguous();
  const geometry::SelfIntersections x =
      geometry::find_self_intersections(at::cat(verts, 0), all_faces, 1 << 22);
  const at::Tensor pairs = x.pairs.contiguous();
  const int64_t* pp = pairs.data_ptr<int64_t>();
  const int64_t* af = all_faces.data_ptr<int64_t>();
  auto owner = [&](int64_t face) {
    return static_cast<int>(std::upper_bound(face_start.begin(), face_start.end(), face) -
                            face_start.begin()) -
           1;
  };
  auto flag_face = [&](int o, int64_t face) {
    for (int k = 0; k < 3; ++k) check.bad[o - 1][af[3 * face + k] - vert_start[o]] = 1;
  };
  for (int64_t q = 0; q < pairs.size(0); ++q) {
    int64_t a = pp[2 * q], b = pp[2 * q + 1];
    int oa = owner(a), ob = owner(b);
    if (oa > ob) std::swap(a, b), std::swap(oa, ob);
    if (ob == 0) continue;  // the body's own (pose) self-contact is not ours
    if (oa == ob) {
      ++check.layers[oa - 1].self_crossings;
    } else if (oa == 0) {
      ++check.body_crossings;
      flag_face(ob, b);
    } else {
      ++pair[oa - 1][ob - 1].crossings;
      flag_face(ob, b);  // the outer one moves
    }
  }
  for (std::size_t i = 0; i < G; ++i) {
    for (std::size_t j = i + 1; j < G; ++j) check.pairs.push_back(pair[i][j]);
  }
  return check;
}

}  // namespace dama::synth

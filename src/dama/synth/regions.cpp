#include "dama/synth/regions.h"

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/core/labels.h"

namespace dama::synth {
namespace {

using geometry::Vec3;
constexpr double kPi = 3.14159265358979323846;

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

bool is_arm(BodyPart p) {
  return p == BodyPart::kLeftArm || p == BodyPart::kRightArm;
}
bool is_leg(BodyPart p) {
  return p == BodyPart::kLeftLeg || p == BodyPart::kRightLeg;
}

// Skeleton-relative cut heights of one garment.
struct Cuts {
  double hem_y = 0;      // upper/outer hem, lower waist
  double sleeve = 0;     // arc length from the shoulder (m)
  double leg = 0;        // arc length from the hip (m)
  double neck_back = 0;  // neckline height at the back and the front
  double neck_front = 0;
  double open_half_width = 0;  // open jacket: half width of the front opening at the hem
  Vec3 neck{}, pelvis{};
  double eye_y = 0;
  Vec3 head{};
};

Cuts make_cuts(const BodyFrame& body, const GarmentSpec& g) {
  const Skeleton& sk = body.skeleton;
  Cuts c;
  c.neck = sk.at(joint::kNeck);
  c.pelvis = sk.at(joint::kPelvis);
  c.head = sk.at(joint::kHead);
  c.eye_y = sk.joints.size() > 24 ? 0.5 * (sk.at(23).y + sk.at(24).y) : c.head.y + 0.06;
  switch (g.kind) {
    case GarmentKind::kTShirt:
    case GarmentKind::kLongSleeve:
      c.hem_y = std::max(sk.crotch_y + 0.07, sk.hip_y + g.hem);
      c.sleeve = g.kind == GarmentKind::kTShirt ? g.length * sk.upper_arm : g.length * sk.arm;
      c.neck_back = c.neck.y + 0.015;
      c.neck_front = c.neck.y - 0.045;
      break;
    case GarmentKind::kJacket:
      c.hem_y = std::max(sk.crotch_y + 0.07, sk.hip_y + g.hem);
      c.sleeve = g.length * sk.arm;
      c.neck_back = c.neck.y + 0.04;
      c.neck_front = c.neck.y - 0.02;
      c.open_half_width = 0.035;
      break;
    case GarmentKind::kTrousers:
    case GarmentKind::kShorts:
      c.hem_y = c.pelvis.y + g.hem;
      c.leg = g.length * (g.kind == GarmentKind::kTrousers ? sk.leg : sk.thigh);
      break;
    case GarmentKind::kShoes:
    case GarmentKind::kHair:
      break;
  }
  return c;
}

// Neckline height at the rest point p (lower at the front).
double neckline(const Cuts& c, Vec3 p) {
  const double dx = p.x - c.neck.x, dz = p.z - c.neck.z;
  const double r = std::sqrt(dx * dx + dz * dz);
  const double front = r > 1e-9 ? std::max(0.0, dz / r) : 0.0;
  return c.neck_back + (c.neck_front - c.neck_back) * std::pow(front, 1.5);
}

// Hairline height around the head (forehead, temples, nape).
double hairline(const Cuts& c, Vec3 p, bool long_hair) {
  const double dx = p.x - c.head.x, dz = p.z - c.head.z;
  const double r = std::sqrt(dx * dx + dz * dz);
  const double cz = r > 1e-9 ? dz / r : 0.0;
  const double front = c.eye_y + 0.05, side = c.eye_y + 0.0;
  const double back = c.eye_y - (long_hair ? 0.1 : 0.055);
  return side + (front - side) * smoothstep(0.2, 0.85, cz) +
         (back - side) * smoothstep(0.0, 0.7, -cz);
}

// Signed inclusion margin (m, > 0 inside) of vertex frame fr for garment g.
double inclusion(const GarmentSpec& g, const Cuts& c, const VertexFrame& fr, const Skeleton& sk) {
  const Vec3 p = fr.rest;
  switch (g.kind) {
    case GarmentKind::kTShirt:
    case GarmentKind::kLongSleeve:
    case GarmentKind::kJacket: {
      double m;
      if (fr.part == BodyPart::kHead) return -1;
      if (is_arm(fr.part)) {
        m = c.sleeve - fr.along;
      } else {
        m = std::min(p.y - c.hem_y, neckline(c, p) - p.y);
      }
      if (g.kind == GarmentKind::kJacket && g.open_front && !is_arm(fr.part)) {
        // Front opening, widening towards the collar (lapels).
        const double dz = p.z - c.pelvis.z;
        if (dz > 0) {
          const double t = smoothstep(c.hem_y + 0.25, c.neck.y - 0.02, p.y);
          const double half = c.open_half_width + 0.05 * t;
          m = std::min(m, std::abs(p.x - c.pelvis.x) - half);
        }
      }
      return m;
    }
    case GarmentKind::kTrousers:
    case GarmentKind::kShorts:
      if (fr.part == BodyPart::kTorso) return c.hem_y - p.y;
      if (is_leg(fr.part)) return std::min(c.hem_y - p.y, c.leg - fr.along);
      return -1;
    case GarmentKind::kShoes: {
      if (!is_leg(fr.part)) return -1;
      const int ankle = fr.part == BodyPart::kLeftLeg ? joint::kLeftAnkle : joint::kRightAnkle;
      return sk.at(ankle).y + g.length - p.y;
    }
    case GarmentKind::kHair: {
      const bool long_hair = g.length > 0.5;
      if (fr.part != BodyPart::kHead && !(long_hair && fr.part == BodyPart::kNeck)) return -1;
      return p.y - hairline(c, p, long_hair);
    }
  }
  return -1;
}

// Intended offset (m) before layering: base offset, looseness profile, wrinkles.
double intended_offset(const GarmentSpec& g, const Cuts& c, const VertexFrame& fr,
                       const GradientNoise& noise) {
  const Vec3 p = fr.rest;
  const double o = g.offset, l = g.looseness;
  double d = o;
  double along_stretch = 1, around_stretch = 1;  // wrinkle anisotropy
  switch (g.kind) {
    case GarmentKind::kTShirt:
    case GarmentKind::kLongSleeve:
    case GarmentKind::kJacket: {
      const double body_loose = g.kind == GarmentKind::kJacket ? 0.5 : 0.25;
      if (is_arm(fr.part)) {
        d += l * (body_loose + 0.6 * smoothstep(0.08, 0.0, c.sleeve - fr.along));
        along_stretch = 2.5;  // rings of folds around the sleeve
      } else {
        // Hanging from the shoulders: tighter on top, flaring towards the hem.
        d *= 1.0 - 0.35 * std::max(0.0, fr.rest_normal.y);
        d += l * (body_loose + (1 - body_loose) * smoothstep(0.18, 0.0, p.y - c.hem_y));
        around_stretch = 2.0;  // vertical drape folds
      }
      break;
    }
    case GarmentKind::kTrousers:
    case GarmentKind::kShorts:
      if (is_leg(fr.part)) {
        d += l * smoothstep(0.2 * c.leg, c.leg, fr.along);
        along_stretch = 2.5;
      } else {
        d += 0.15 * l * smoothstep(c.hem_y - 0.05, c.hem_y - 0.2, p.y);
      }
      break;
    case GarmentKind::kShoes:
      // Sole under the foot, a little room at the toes.
      d += l * smoothstep(-0.3, -0.75, fr.rest_normal.y) +
           0.004 * smoothstep(0.3, 0.8, fr.rest_normal.z);
      break;
    case GarmentKind::kHair: {
      const double above = p.y - hairline(c, p, g.length > 0.5);
      d += l * smoothstep(0.0, 0.06, above) * (0.75 + 0.25 * std::max(0.0, fr.rest_normal.y));
      around_stretch = 3.0;  // strands
      break;
    }
  }
  // Wrinkles: positive smooth noise, anisotropic by stretching one coordinate.
  const double inv = 1.0 / g.wrinkle_scale;
  const Vec3 dir{0.577, 0.577, 0.577};
  Vec3 q = inv * p;
  q = q + (inv * fr.along * (along_stretch - 1)) * dir;
  q = q + (inv * fr.around * 0.12 * (around_stretch - 1)) * Vec3{-0.577, 0.577, -0.577};
  const double w = 0.5 + 0.5 * noise.fractal(q, 3);
  return d + g.wrinkle * std::clamp(w, 0.0, 1.0);
}

}  // namespace

geometry::Vec3 GarmentRegion::base_point(const BodyFrame& body, int64_t v) const {
  const int64_t u = snap_to.empty() ? -1 : snap_to[v];
  if (u < 0) return body.posed[v];
  const double t = snap_t[v];
  return (1 - t) * body.posed[v] + t * body.posed[u];
}

geometry::Vec3 GarmentRegion::base_normal(const BodyFrame& body, int64_t v) const {
  const int64_t u = snap_to.empty() ? -1 : snap_to[v];
  if (u < 0) return body.normal[v];
  const double t = snap_t[v];
  return geometry::normalized((1 - t) * body.normal[v] + t * body.normal[u]);
}

int64_t GarmentRegion::num_faces() const {
  return std::count(face_in.begin(), face_in.end(), std::uint8_t{1});
}

std::vector<std::uint8_t> region_vertices(const BodyFrame& body,
                                          const std::vector<std::uint8_t>& face_in) {
  std::vector<std::uint8_t> v(static_cast<std::size_t>(body.num_vertices), 0);
  for (int64_t f = 0; f < body.num_faces; ++f) {
    if (!face_in[f]) continue;
    for (int64_t k : body.faces[f]) v[k] = 1;
  }
  return v;
}

namespace {

// Components of faces where in[f] == want, edge-connected; returns ids and sizes.
std::vector<int64_t> face_components(const BodyFrame& body, const std::vector<std::uint8_t>& in,
                                     std::uint8_t want, std::vector<int64_t>& sizes) {
  std::vector<int64_t> id(static_cast<std::size_t>(body.num_faces), -1), stack;
  sizes.clear();
  for (int64_t s = 0; s < body.num_faces; ++s) {
    if (in[s] != want || id[s] >= 0) continue;
    const int64_t c = static_cast<int64_t>(sizes.size());
    sizes.push_back(0);
    stack.push_back(s);
    id[s] = c;
    while (!stack.empty()) {
      const int64_t f = stack.back();
      stack.pop_back();
      ++sizes[c];
      for (int64_t k = body.ff_offsets[f]; k < body.ff_offsets[f + 1]; ++k) {
        const int64_t g = body.ff[k];
        if (in[g] == want && id[g] < 0) {
          id[g] = c;
          stack.push_back(g);
        }
      }
    }
  }
  return id;
}

int count_in_neighbours(const BodyFrame& body, const std::vector<std::uint8_t>& in, int64_t f) {
  int n = 0;
  for (int64_t k = body.ff_offsets[f]; k < body.ff_offsets[f + 1]; ++k) n += in[body.ff[k]] ? 1 : 0;
  return n;
}

// Number of fans (maximal edge-connected runs) formed by the selected faces around vertex v.
int fans_at(const BodyFrame& body, const std::vector<std::uint8_t>& in, int64_t v) {
  std::vector<int64_t> sel;
  for (int64_t k = body.vf_offsets[v]; k < body.vf_offsets[v + 1]; ++k) {
    if (in[body.vf[k]]) sel.push_back(body.vf[k]);
  }
  if (sel.size() <= 1) return static_cast<int>(sel.size());
  // Union-find over the selected faces joined by a shared edge through v.
  std::vector<int> parent(sel.size());
  for (std::size_t i = 0; i < sel.size(); ++i) parent[i] = static_cast<int>(i);
  auto find = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t i = 0; i < sel.size(); ++i) {
    for (std::size_t j = i + 1; j < sel.size(); ++j) {
      int shared = 0;
      for (int64_t a : body.faces[sel[i]]) {
        for (int64_t b : body.faces[sel[j]]) shared += (a == b) ? 1 : 0;
      }
      if (shared >= 2) parent[find(static_cast<int>(i))] = find(static_cast<int>(j));
    }
  }
  int fans = 0;
  for (std::size_t i = 0; i < sel.size(); ++i)
    fans += find(static_cast<int>(i)) == static_cast<int>(i);
  return fans;
}

}  // namespace

void clean_region(const BodyFrame& body, std::vector<std::uint8_t>& in) {
  const int64_t F = body.num_faces;
  for (int round = 0; round < 8; ++round) {
    bool changed = false;
    // Boundary smoothing: drop faces held by at most one edge, add faces held by two or more.
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<std::uint8_t> next = in;
      for (int64_t f = 0; f < F; ++f) {
        const int n = count_in_neighbours(body, in, f);
        if (in[f] && n <= 1) next[f] = 0;
        if (!in[f] && n >= 2) next[f] = 1;
      }
      if (next != in) changed = true;
      in.swap(next);
    }
    // Islands: keep components with at least 5 % of the largest one's faces.
    std::vector<int64_t> sizes;
    std::vector<int64_t> id = face_components(body, in, 1, sizes);
    if (!sizes.empty()) {
      const int64_t largest = *std::max_element(sizes.begin(), sizes.end());
      for (int64_t f = 0; f < F; ++f) {
        if (in[f] && sizes[id[f]] * 20 < largest) in[f] = 0, changed = true;
      }
    }
    // Holes: fill complement components smaller than 1 % of the region (at least 64 faces).
    const int64_t region = std::count(in.begin(), in.end(), std::uint8_t{1});
    id = face_components(body, in, 0, sizes);
    const int64_t hole_limit = std::max<int64_t>(64, region / 100);
    for (int64_t f = 0; f < F; ++f) {
      if (!in[f] && sizes[id[f]] < hole_limit) in[f] = 1, changed = true;
    }
    // Pinches: fill every face around a vertex whose selected faces form several fans.
    const std::vector<std::uint8_t> verts = region_vertices(body, in);
    for (int64_t v = 0; v < body.num_vertices; ++v) {
      if (!verts[v] || fans_at(body, in, v) <= 1) continue;
      for (int64_t k = body.vf_offsets[v]; k < body.vf_offsets[v + 1]; ++k) in[body.vf[k]] = 1;
      changed = true;
    }
    if (!changed) return;
  }
}

PatternCoords pattern_coords(const BodyFrame& body, int64_t v, GarmentKind kind) {
  const VertexFrame& fr = body.frame[v];
  PatternCoords c;
  c.rest = fr.rest;
  c.along = fr.along;
  const double radius = is_arm(fr.part) ? 0.05 : is_leg(fr.part) ? 0.08 : 0.15;
  c.around = fr.around * radius;
  if (kind == GarmentKind::kHair) {
    // Strands: the colour noise varies quickly around the head, slowly downwards.
    c.rest = fr.rest + (fr.around * 0.1 * 3.0) * Vec3{0.577, -0.577, 0.577};
  }
  return c;
}

PatternCoords pattern_coords(const BodyFrame& body, const GarmentRegion& region, int64_t v) {
  PatternCoords c = pattern_coords(body, v, region.spec.kind);
  const int64_t u = region.snap_to.empty() ? -1 : region.snap_to[v];
  if (u < 0) return c;
  const PatternCoords cu = pattern_coords(body, u, region.spec.kind);
  const double t = region.snap_t[v];
  c.rest = (1 - t) * c.rest + t * cu.rest;
  c.along = (1 - t) * c.along + t * cu.along;
  if (std::abs(cu.around - c.around) < 0.5) c.around = (1 - t) * c.around + t * cu.around;
  return c;
}

namespace {

// Slides region boundary vertices along one body edge to the zero crossing of the inclusion
// margin, so that hems, cuffs and necklines follow the cut line instead of face edges. Moves
// that would fold a face are undone.
void snap_boundary(const BodyFrame& body, GarmentRegion& r, const std::vector<double>& margin) {
  const int64_t V = body.num_vertices;
  r.snap_to.assign(static_cast<std::size_t>(V), -1);
  r.snap_t.assign(static_cast<std::size_t>(V), 0.f);
  constexpr double kMaxSlide = 0.6;
  for (int64_t v = 0; v < V; ++v) {
    if (!r.vertex_in[v]) continue;
    bool boundary = false;
    for (int64_t k = body.vf_offsets[v]; k < body.vf_offsets[v + 1]; ++k)
      boundary |= !r.face_in[body.vf[k]];
    if (!boundary) continue;
    const bool inside = margin[v] >= 0;
    double best_t = 2;
    int64_t best_u = -1;
    for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k) {
      const int64_t u = body.adj[k];
      if (inside == (margin[u] >= 0)) continue;
      // Inside vertices only slide outwards over edges leaving the region (not along it).
      if (inside && r.vertex_in[u]) {
        bool shared_region_face = false;
        for (int64_t q = body.vf_offsets[v]; q < body.vf_offsets[v + 1]; ++q) {
          const auto& f = body.faces[body.vf[q]];
          if (r.face_in[body.vf[q]] && (f[0] == u || f[1] == u || f[2] == u))
            shared_region_face = true;
        }
        if (shared_region_face) continue;
      }
      const double t = margin[v] / (margin[v] - margin[u]);
      if (t < best_t) best_t = t, best_u = u;
    }
    if (best_u < 0 || best_t < 1e-3) continue;
    r.snap_to[v] = best_u;
    r.snap_t[v] = static_cast<float>(std::min(best_t, kMaxSlide));
  }
  // Undo snaps that turn a region face over or squash it.
  for (int pass = 0; pass < 3; ++pass) {
    bool undone = false;
    for (int64_t f = 0; f < body.num_faces; ++f) {
      if (!r.face_in[f]) continue;
      const auto& t = body.faces[f];
      if (r.snap_to[t[0]] < 0 && r.snap_to[t[1]] < 0 && r.snap_to[t[2]] < 0) continue;
      const Vec3 a0 = body.posed[t[0]], b0 = body.posed[t[1]], c0 = body.posed[t[2]];
      const Vec3 a = r.base_point(body, t[0]), b = r.base_point(body, t[1]),
                 c = r.base_point(body, t[2]);
      const Vec3 n0 = geometry::cross(b0 - a0, c0 - a0), n = geometry::cross(b - a, c - a);
      if (geometry::dot(n, n0) > 0.2 * geometry::dot(n0, n0)) continue;
      for (int64_t k : t) r.snap_to[k] = -1;
      undone = true;
    }
    if (!undone) break;
  }
}

}  // namespace

GarmentRegion make_region(const BodyFrame& body, const GarmentSpec& spec) {
  GarmentRegion r;
  r.spec = spec;
  const Cuts cuts = make_cuts(body, spec);
  const std::size_t V = static_cast<std::size_t>(body.num_vertices);
  std::vector<double> margin(V);
  for (std::size_t v = 0; v < V; ++v)
    margin[v] = inclusion(spec, cuts, body.frame[v], body.skeleton);
  r.face_in.assign(static_cast<std::size_t>(body.num_faces), 0);
  for (int64_t f = 0; f < body.num_faces; ++f) {
    const auto& t = body.faces[f];
    r.face_in[f] = (margin[t[0]] + margin[t[1]] + margin[t[2]]) > 0 ? 1 : 0;
  }
  clean_region(body, r.face_in);
  require(r.num_faces() > 0, "synth",
          std::string("the ") + garment_kind_name(spec.kind) + " region on the body is empty");
  r.vertex_in = region_vertices(body, r.face_in);
  snap_boundary(body, r, margin);
  const GradientNoise noise(spec.pattern.seed ^ 0x9e3779b97f4a7c15ull);
  r.offset.assign(V, 0.f);
  for (std::size_t v = 0; v < V; ++v) {
    if (r.vertex_in[v])
      r.offset[v] = static_cast<float>(intended_offset(spec, cuts, body.frame[v], noise));
  }
  (void)kPi;
  return r;
}

}  // namespace dama::synth

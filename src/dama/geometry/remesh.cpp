#include "dama/geometry/remesh.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

namespace dama::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;

double angle_at(Vec3 at, Vec3 b, Vec3 c) {
  const Vec3 u = b - at, v = c - at;
  return std::atan2(norm(cross(u, v)), dot(u, v));
}

double min_angle(Vec3 a, Vec3 b, Vec3 c) {
  return std::min({angle_at(a, b, c), angle_at(b, c, a), angle_at(c, a, b)});
}

class Remesher {
 public:
  Remesher(const PlainTriMesh& in, const RemeshOptions& o) : opt_(o) {
    pos_ = in.vertices;
    alive_v_.assign(pos_.size(), 1);
    vf_.resize(pos_.size());
    for (const auto& t : in.faces) {
      add_face({static_cast<int>(t[0]), static_cast<int>(t[1]), static_cast<int>(t[2])});
    }
  }

  void run(RemeshStats* stats) {
    for (int it = 0; it < opt_.iterations; ++it) {
      update_targets();
      for (int round = 0; round < 10 && split_long_edges() > 0; ++round) {
      }
      collapse_short_edges();
      flip_edges(/*delaunay=*/false);
      relax_and_project();
    }
    for (int it = 0; it < opt_.polish_iterations; ++it) {
      for (int round = 0; round < 3 && flip_edges(/*delaunay=*/true) > 0; ++round) {
      }
      relax_and_project();
    }
    for (int round = 0; round < 3 && flip_edges(/*delaunay=*/true) > 0; ++round) {
    }
    if (stats) *stats = stats_;
  }

  PlainTriMesh result() const {
    PlainTriMesh out;
    std::vector<int64_t> remap(pos_.size(), -1);
    for (size_t v = 0; v < pos_.size(); ++v) {
      if (alive_v_[v] && !vf_[v].empty()) {
        remap[v] = static_cast<int64_t>(out.vertices.size());
        out.vertices.push_back(pos_[v]);
      }
    }
    for (size_t f = 0; f < tri_.size(); ++f) {
      if (!alive_f_[f]) continue;
      out.faces.push_back({remap[tri_[f][0]], remap[tri_[f][1]], remap[tri_[f][2]]});
    }
    return out;
  }

 private:
  using Tri = std::array<int, 3>;

  // ---- connectivity -----------------------------------------------------------------------
  int add_face(Tri t) {
    tri_.push_back(t);
    alive_f_.push_back(1);
    const int f = static_cast<int>(tri_.size()) - 1;
    for (int v : t) vf_[v].push_back(f);
    return f;
  }
  void detach(int f) {
    for (int v : tri_[f]) {
      auto& list = vf_[v];
      list.erase(std::find(list.begin(), list.end(), f));
    }
  }
  void set_face(int f, Tri t) {
    detach(f);
    tri_[f] = t;
    for (int v : t) vf_[v].push_back(f);
  }
  void kill_face(int f) {
    detach(f);
    alive_f_[f] = 0;
  }
  int add_vertex(Vec3 p, double target) {
    pos_.push_back(p);
    alive_v_.push_back(1);
    vf_.emplace_back();
    target_.push_back(target);
    return static_cast<int>(pos_.size()) - 1;
  }
  static bool has_directed(const Tri& t, int a, int b) {
    for (int k = 0; k < 3; ++k) {
      if (t[k] == a && t[(k + 1) % 3] == b) return true;
    }
    return false;
  }
  static int third(const Tri& t, int a, int b) {
    for (int v : t) {
      if (v != a && v != b) return v;
    }
    return -1;
  }
  // The faces on edge (a, b): f1 runs a→b, f2 runs b→a. False unless exactly those two.
  bool edge_faces(int a, int b, int& f1, int& f2) const {
    f1 = f2 = -1;
    int count = 0;
    for (int f : vf_[a]) {
      const Tri& t = tri_[f];
      if (t[0] != b && t[1] != b && t[2] != b) continue;
      ++count;
      (has_directed(t, a, b) ? f1 : f2) = f;
    }
    return count == 2 && f1 >= 0 && f2 >= 0;
  }
  bool edge_exists(int a, int b) const {
    for (int f : vf_[a]) {
      const Tri& t = tri_[f];
      if (t[0] == b || t[1] == b || t[2] == b) return true;
    }
    return false;
  }
  void neighbours(int v, std::vector<int>& out) const {
    out.clear();
    for (int f : vf_[v]) {
      for (int w : tri_[f]) {
        if (w != v) out.push_back(w);
      }
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }
  int valence(int v) const { return static_cast<int>(vf_[v].size()); }
  Vec3 face_cross(const Tri& t) const {
    return cross(pos_[t[1]] - pos_[t[0]], pos_[t[2]] - pos_[t[0]]);
  }
  double target(int a, int b) const { return 0.5 * (target_[a] + target_[b]); }

  std::vector<std::pair<int, int>> edges() const {
    std::vector<std::pair<int, int>> out;
    for (size_t f = 0; f < tri_.size(); ++f) {
      if (!alive_f_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int a = tri_[f][k], b = tri_[f][(k + 1) % 3];
        if (a < b) out.emplace_back(a, b);
      }
    }
    return out;
  }

  // ---- operations -------------------------------------------------------------------------
  void update_targets() {
    target_.resize(pos_.size());
    at::parallel_for(0, static_cast<int64_t>(pos_.size()), 256, [&](int64_t b, int64_t e) {
      for (int64_t v = b; v < e; ++v) {
        if (alive_v_[v]) target_[v] = opt_.target_length(pos_[v]);
      }
    });
  }

  int split_long_edges() {
    int count = 0;
    for (const auto& [a, b] : edges()) {
      if (norm(pos_[a] - pos_[b]) <= 4.0 / 3.0 * target(a, b)) continue;
      int f1, f2;
      if (!edge_faces(a, b, f1, f2)) continue;
      const int c = third(tri_[f1], a, b), d = third(tri_[f2], a, b);
      const int m = add_vertex(0.5 * (pos_[a] + pos_[b]), target(a, b));
      set_face(f1, {a, m, c});
      add_face({m, b, c});
      set_face(f2, {b, m, d});
      add_face({m, a, d});
      ++count;
    }
    stats_.splits += count;
    return count;
  }

  bool normals_ok_after_move(int moved, int other, Vec3 p, int skip1, int skip2,
                             Vec3 reference) const {
    // Faces around `moved` (not the collapsing pair) with `moved` at p and `other` merged in.
    for (int f : vf_[moved]) {
      if (f == skip1 || f == skip2) continue;
      const Tri& t = tri_[f];
      Vec3 q[3];
      for (int k = 0; k < 3; ++k) q[k] = (t[k] == moved || t[k] == other) ? p : pos_[t[k]];
      const Vec3 n_new = cross(q[1] - q[0], q[2] - q[0]);
      const Vec3 n_old = face_cross(t);
      const double len_new = norm(n_new), len_old = norm(n_old);
      if (!(len_new > 0)) return false;
      const double tiny = 1e-6 * target_[moved] * target_[moved];
      const Vec3 ref = len_old > tiny ? (1.0 / len_old) * n_old : reference;
      if (dot(n_new, ref) < 0.2 * len_new) return false;
      if (min_angle(q[0], q[1], q[2]) < 2.0 * kPi / 180.0 && len_old > tiny) {
        if (min_angle(pos_[t[0]], pos_[t[1]], pos_[t[2]]) > 2.0 * kPi / 180.0) return false;
      }
    }
    return true;
  }

  void collapse_short_edges() {
    std::vector<std::pair<double, std::pair<int, int>>> order;
    for (const auto& e : edges()) {
      const double len = norm(pos_[e.first] - pos_[e.second]);
      if (len < 0.8 * target(e.first, e.second)) order.push_back({len, e});
    }
    std::sort(order.begin(), order.end());
    std::vector<int> na, nb;
    int count = 0;
    for (const auto& item : order) {
      const int a = item.second.first, b = item.second.second;
      if (!alive_v_[a] || !alive_v_[b]) continue;
      if (norm(pos_[a] - pos_[b]) >= 0.8 * target(a, b)) continue;
      int f1, f2;
      if (!edge_faces(a, b, f1, f2)) continue;
      const int c = third(tri_[f1], a, b), d = third(tri_[f2], a, b);
      if (c == d || valence(c) <= 3 || valence(d) <= 3) continue;
      const int merged_valence = valence(a) + valence(b) - 4;
      if (merged_valence > std::max(opt_.max_valence, std::max(valence(a), valence(b)))) continue;
      neighbours(a, na);
      neighbours(b, nb);
      // Link condition: the endpoints share exactly the two opposite vertices.
      int shared = 0;
      for (int x : na) shared += std::binary_search(nb.begin(), nb.end(), x) ? 1 : 0;
      if (shared != 2) continue;
      const Vec3 p = 0.5 * (pos_[a] + pos_[b]);
      bool ok = true;
      for (const auto* list : {&na, &nb}) {
        for (int x : *list) {
          if (x != a && x != b && norm(p - pos_[x]) > 4.0 / 3.0 * target(b, x)) ok = false;
        }
      }
      if (!ok) continue;
      Vec3 reference{};
      for (int f : vf_[a]) reference = reference + face_cross(tri_[f]);
      for (int f : vf_[b]) reference = reference + face_cross(tri_[f]);
      reference = normalized(reference);
      if (!normals_ok_after_move(a, b, p, f1, f2, reference) ||
          !normals_ok_after_move(b, a, p, f1, f2, reference)) {
        continue;
      }
      kill_face(f1);
      kill_face(f2);
      const std::vector<int> faces_of_a = vf_[a];
      for (int f : faces_of_a) {
        Tri t = tri_[f];
        for (int& v : t) {
          if (v == a) v = b;
        }
        set_face(f, t);
      }
      alive_v_[a] = 0;
      pos_[b] = p;
      ++count;
    }
    stats_.collapses += count;
  }

  int flip_edges(bool delaunay) {
    int count = 0;
    for (const auto& [a, b] : edges()) {
      int f1, f2;
      if (!edge_faces(a, b, f1, f2)) continue;
      const int c = third(tri_[f1], a, b), d = third(tri_[f2], a, b);
      if (c == d || valence(a) <= 3 || valence(b) <= 3 || edge_exists(c, d)) continue;
      const Vec3 n1 = face_cross(tri_[f1]), n2 = face_cross(tri_[f2]);
      const Vec3 u1 = normalized(n1), u2 = normalized(n2);
      if (dot(u1, u2) < 0.5) continue;  // a crease: keep the geometry
      const Vec3 pa = pos_[a], pb = pos_[b], pc = pos_[c], pd = pos_[d];
      if (delaunay) {
        if (angle_at(pc, pa, pb) + angle_at(pd, pa, pb) <= kPi + 1e-9) continue;
        if (std::min(min_angle(pa, pd, pc), min_angle(pb, pc, pd)) <=
            std::min(min_angle(pa, pb, pc), min_angle(pb, pa, pd))) {
          continue;
        }
      } else {
        auto dev = [](int v) { return (v - 6) * (v - 6); };
        const int before = dev(valence(a)) + dev(valence(b)) + dev(valence(c)) + dev(valence(d));
        const int after =
            dev(valence(a) - 1) + dev(valence(b) - 1) + dev(valence(c) + 1) + dev(valence(d) + 1);
        if (after >= before) continue;
      }
      const Vec3 avg = normalized(u1 + u2);
      const Vec3 m1 = cross(pd - pa, pc - pa), m2 = cross(pc - pb, pd - pb);
      if (dot(m1, avg) < 0.3 * norm(m1) || dot(m2, avg) < 0.3 * norm(m2)) continue;
      if (!(norm(m1) > 0) || !(norm(m2) > 0)) continue;
      set_face(f1, {a, d, c});
      set_face(f2, {b, c, d});
      ++count;
    }
    stats_.flips += count;
    return count;
  }

  void relax_and_project() {
    const int64_t V = static_cast<int64_t>(pos_.size());
    std::vector<Vec3> next(pos_);
    at::parallel_for(0, V, 256, [&](int64_t begin, int64_t end) {
      for (int64_t v = begin; v < end; ++v) {
        if (!alive_v_[v] || vf_[v].empty()) continue;
        Vec3 centroid{}, normal{};
        double area = 0;
        for (int f : vf_[v]) {
          const Tri& t = tri_[f];
          const Vec3 n = face_cross(t);
          const double A = norm(n);
          centroid = centroid + A * ((1.0 / 3.0) * (pos_[t[0]] + pos_[t[1]] + pos_[t[2]]));
          normal = normal + n;
          area += A;
        }
        if (!(area > 0)) continue;
        const Vec3 n = normalized(normal);
        Vec3 step = (1.0 / area) * centroid - pos_[v];
        step = step - dot(step, n) * n;
        next[v] = opt_.project(pos_[v] + opt_.relax * step);
      }
    });
    // Keep a move only if no incident face flips (against its current orientation).
    for (int64_t v = 0; v < V; ++v) {
      if (!alive_v_[v]) continue;
      bool ok = true;
      for (int f : vf_[v]) {
        const Tri& t = tri_[f];
        Vec3 q[3];
        for (int k = 0; k < 3; ++k) q[k] = t[k] == v ? next[v] : pos_[t[k]];
        const Vec3 n_old = face_cross(t);
        const double tiny = 1e-8 * target_[v] * target_[v];
        if (norm(n_old) > tiny && dot(cross(q[1] - q[0], q[2] - q[0]), n_old) <= 0) ok = false;
      }
      if (ok) pos_[v] = next[v];
    }
  }

  RemeshOptions opt_;
  std::vector<Vec3> pos_;
  std::vector<double> target_;
  std::vector<char> alive_v_;
  std::vector<std::vector<int>> vf_;
  std::vector<Tri> tri_;
  std::vector<char> alive_f_;
  RemeshStats stats_;
};

}  // namespace

PlainTriMesh remesh_isotropic(const PlainTriMesh& mesh, const RemeshOptions& options,
                              RemeshStats* stats) {
  Remesher r(mesh, options);
  r.run(stats);
  return r.result();
}

}  // namespace dama::geometry

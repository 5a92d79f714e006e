#include "dama/body/builtin.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>

#include "dama/body/builtin_cache.h"
#include "dama/body/builtin_figure.h"
#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/geometry/isosurface.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/remesh.h"
#include "dama/geometry/trimesh.h"

namespace dama::body {
namespace {

using figure::Figure;
using figure::Primitive;
using geometry::Vec3;

// Bump when the generation code changes in a way the fingerprint below cannot see (it covers
// the figure's joints and primitives, the face count and these constants).
constexpr int64_t kGeneratorVersion = 1;
constexpr double kGridSpacing = 0.007;  // marching-tetrahedra grid before remeshing
constexpr double kStatureStep = 0.10;   // β0 = +1 → 10 cm
constexpr double kGirthStep = 0.10;     // β1 = +1 → 10 % thicker
constexpr double kShoulderStep = 0.05;  // β2 = +1 → 5 cm wider
constexpr double kHipStep = 0.05;       // β3 = +1 → 5 cm wider
constexpr int kMaxInfluences = 4;
constexpr double kCorrectiveAlpha = 0.37;  // pose corrective strength (see pose_correctives)

// ---- mesh -----------------------------------------------------------------------------------

geometry::PlainTriMesh build_surface(const Figure& fig, int64_t target_faces) {
  geometry::IsosurfaceOptions iso;
  const geometry::Box3 box = fig.bounds();
  iso.lo = box.lo;
  iso.hi = box.hi;
  iso.spacing = kGridSpacing;
  iso.lipschitz = 1.5;
  const auto t0 = std::chrono::steady_clock::now();
  const geometry::PlainTriMesh raw = geometry::extract_isosurface(
      [&fig](const double* xyz, int64_t n, double* out) { fig.values(xyz, n, out); }, iso);
  const double t_iso = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // Edge length for the requested face count: F ≈ Σ area / (√3/4 · (L0·s)²).
  double weighted_area = 0;
  for (size_t f = 0; f < raw.faces.size(); f += 4) {
    const Vec3 a = raw.vertices[raw.faces[f][0]], b = raw.vertices[raw.faces[f][1]],
               c = raw.vertices[raw.faces[f][2]];
    const double s = fig.sizing((1.0 / 3.0) * (a + b + c));
    weighted_area += 4 * 0.5 * norm(cross(b - a, c - a)) / (s * s);
  }
  // Remeshed triangles are a little smaller than equilateral ones of the target length.
  const double L0 = 1.0 * std::sqrt(weighted_area / (std::sqrt(3.0) / 4.0 * target_faces));

  geometry::RemeshOptions opt;
  opt.target_length = [&fig, L0](Vec3 p) { return L0 * fig.sizing(p); };
  opt.project = [&fig](Vec3 p) { return fig.project(p); };
  opt.iterations = 6;
  opt.polish_iterations = 4;
  geometry::RemeshStats stats;
  geometry::PlainTriMesh mesh = geometry::remesh_isotropic(raw, opt, &stats);
  log_verbose("built-in body: ", raw.faces.size(), " marching-tetrahedra faces (", t_iso, " s) → ",
              mesh.faces.size(), " faces (edge length ", L0, " m; ", stats.splits, " splits, ",
              stats.collapses, " collapses, ", stats.flips, " flips)");
  return mesh;
}

// ---- skinning -------------------------------------------------------------------------------

double smoothstep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Smooth step from 0 to 1 across [centre − half, centre + half].
double ramp(double x, double centre, double half) {
  return smoothstep((x - centre) / (2 * half) + 0.5);
}

// Redistributes each vertex's total hand weight (wrist + fingers, as blended and smoothed)
// over the hand's chains with compact transitions: thumb or fingers by the primitives' fields,
// neighbouring fingers across the mitten, neighbouring phalanges along each finger. A vertex
// then depends on at most two fingers and two phalanges each, so pruning to four influences
// does not cut visible weight and the weights stay smooth.
void structure_hand_weights(const Figure& fig, const at::Tensor& vertices, std::vector<double>& w) {
  const auto& J = fig.joints();
  const auto& prims = fig.primitives();
  const int64_t V = vertices.size(0);
  const at::Tensor vd = vertices.to(at::kDouble).contiguous();
  const double* vp = vd.data_ptr<double>();
  for (const bool left : {true, false}) {
    const int wrist = left ? kLeftWrist : kRightWrist;
    const double side = left ? 1.0 : -1.0;
    std::vector<int> hand_joints = {wrist};
    for (int k = 0; k < 15; ++k)
      hand_joints.push_back(static_cast<int>(finger_joint(left, 0, 0)) + k);
    auto is_thumb = [&](int bone) {
      return bone >= finger_joint(left, kThumb, 0) && bone <= finger_joint(left, kThumb, 2);
    };
    auto is_hand = [&](int bone) {
      return std::find(hand_joints.begin(), hand_joints.end(), bone) != hand_joints.end();
    };
    // Fingers ordered across the mitten (decreasing z): index, middle, ring, pinky.
    const Finger order[4] = {kIndex, kMiddle, kRing, kPinky};
    const Vec3 t1 = J[finger_joint(left, kThumb, 0)], t2 = J[finger_joint(left, kThumb, 1)],
               t3 = J[finger_joint(left, kThumb, 2)];
    const Vec3 d1 = geometry::normalized(t2 - t1), d2 = geometry::normalized(t3 - t2);
    const Vec3 n1 = d1, n2 = geometry::normalized(d1 + d2), n3 = d2;
    // Ramps between neighbouring joints span up to half of the shorter bone on either side, so
    // at most two phalanges of a chain overlap anywhere.
    const double l1 = norm(t2 - t1), l2 = norm(t3 - t2), l3 = 0.8 * l2;
    at::parallel_for(0, V, 256, [&](int64_t begin, int64_t end) {
      std::vector<double> vals;
      for (int64_t v = begin; v < end; ++v) {
        double* row = &w[v * kNumJoints];
        double H = 0;
        for (int j : hand_joints) H += row[j];
        if (H < 1e-9) continue;
        const Vec3 p{vp[3 * v], vp[3 * v + 1], vp[3 * v + 2]};
        fig.primitive_values(p, vals);
        double f_thumb = 1e9, f_rest = 1e9;
        for (size_t i = 0; i < prims.size(); ++i) {
          if (!is_hand(prims[i].bone)) continue;
          double& nearest = is_thumb(prims[i].bone) ? f_thumb : f_rest;
          nearest = std::min(nearest, vals[i]);
        }
        const double thumb = ramp(f_rest - f_thumb, 0.0, 0.02);
        std::array<double, kNumJoints> hand{};
        // Thumb chain: steps across planes through its joints, normal to the bisector of the
        // neighbouring bones (linear in p, hence continuous).
        const double a1 = ramp(dot(p - t1, n1), 0.0, 0.475 * l1);
        const double a2 = ramp(dot(p - t2, n2), 0.0, 0.475 * std::min(l1, l2));
        const double a3 = ramp(dot(p - t3, n3), 0.0, 0.475 * std::min(l2, l3));
        hand[wrist] += thumb * (1 - a1);
        hand[finger_joint(left, kThumb, 0)] += thumb * (a1 - a2);
        hand[finger_joint(left, kThumb, 1)] += thumb * (a2 - a3);
        hand[finger_joint(left, kThumb, 2)] += thumb * a3;
        // Fingers: across by z between neighbouring finger axes, along by x past the joints.
        const double along = side * p.x;
        for (int i = 0; i < 4; ++i) {
          const double z_here = J[finger_joint(left, order[i], 0)].z;
          double m = 1.0;
          if (i > 0) {
            const double z_prev = J[finger_joint(left, order[i - 1], 0)].z;
            m *= 1 - ramp(p.z, 0.5 * (z_prev + z_here), 0.5 * (z_prev - z_here));
          }
          if (i < 3) {
            const double z_next = J[finger_joint(left, order[i + 1], 0)].z;
            m *= ramp(p.z, 0.5 * (z_here + z_next), 0.5 * (z_here - z_next));
          }
          if (m <= 0) continue;
          const double b1 = side * J[finger_joint(left, order[i], 0)].x;
          const double b2 = side * J[finger_joint(left, order[i], 1)].x;
          const double b3 = side * J[finger_joint(left, order[i], 2)].x;
          const double tip = 0.8 * (b3 - b2);
          const double s1 = ramp(along, b1, 0.475 * (b2 - b1)),
                       s2 = ramp(along, b2, 0.475 * std::min(b2 - b1, b3 - b2)),
                       s3 = ramp(along, b3, 0.475 * std::min(b3 - b2, tip));
          const double share = (1 - thumb) * m;
          hand[wrist] += share * (1 - s1);
          hand[finger_joint(left, order[i], 0)] += share * (s1 - s2);
          hand[finger_joint(left, order[i], 1)] += share * (s2 - s3);
          hand[finger_joint(left, order[i], 2)] += share * s3;
        }
        double total = 0;
        for (int j : hand_joints) total += hand[j];
        for (int j : hand_joints) row[j] = total > 0 ? H * hand[j] / total : (j == wrist ? H : 0.0);
      }
    });
  }
}

// Per-vertex bone weights from the blend of nearby primitives, smoothed over the surface,
// pruned to kMaxInfluences and normalised. Returns (V,55) float32.
at::Tensor skinning_weights(const Figure& fig, const at::Tensor& vertices,
                            const at::Tensor& faces) {
  const int64_t V = vertices.size(0);
  const auto& prims = fig.primitives();
  std::vector<double> w(static_cast<size_t>(V * kNumJoints), 0.0);
  const at::Tensor vd = vertices.to(at::kDouble).contiguous();
  const double* vp = vd.data_ptr<double>();
  at::parallel_for(0, V, 128, [&](int64_t begin, int64_t end) {
    std::vector<double> vals;
    for (int64_t v = begin; v < end; ++v) {
      fig.primitive_values({vp[3 * v], vp[3 * v + 1], vp[3 * v + 2]}, vals);
      const double vmin = *std::min_element(vals.begin(), vals.end());
      double total = 0;
      for (size_t i = 0; i < prims.size(); ++i) {
        const double tau = prims[i].sizing < 0.5 ? 0.009 : 0.012;
        const double x = (vals[i] - vmin) / tau;
        if (x > 12) continue;
        const double e = std::exp(-x);
        w[v * kNumJoints + prims[i].bone] += e;
        total += e;
      }
      for (int64_t j = 0; j < kNumJoints; ++j) w[v * kNumJoints + j] /= total;
    }
  });
  // Diffuse over the surface (uniform neighbours) for smooth transitions.
  const geometry::VertexAdjacency adj = geometry::vertex_adjacency(faces, V);
  const int64_t* off = adj.offsets.data_ptr<int64_t>();
  const int64_t* nb = adj.neighbours.data_ptr<int64_t>();
  std::vector<double> next(w.size());
  auto diffuse = [&](int iterations) {
    for (int it = 0; it < iterations; ++it) {
      at::parallel_for(0, V, 1024, [&](int64_t begin, int64_t end) {
        for (int64_t v = begin; v < end; ++v) {
          const double n = static_cast<double>(off[v + 1] - off[v]);
          for (int64_t j = 0; j < kNumJoints; ++j) {
            double mean = 0;
            for (int64_t x = off[v]; x < off[v + 1]; ++x) mean += w[nb[x] * kNumJoints + j];
            next[v * kNumJoints + j] = 0.5 * w[v * kNumJoints + j] + 0.5 * mean / n;
          }
        }
      });
      std::swap(w, next);
    }
  };
  diffuse(10);
  structure_hand_weights(fig, vertices, w);
  diffuse(3);
  // Keep the largest kMaxInfluences, renormalise.
  at::Tensor out = at::zeros({V, kNumJoints}, at::kFloat);
  float* op = out.data_ptr<float>();
  for (int64_t v = 0; v < V; ++v) {
    std::array<int64_t, kNumJoints> idx{};
    std::iota(idx.begin(), idx.end(), 0);
    const double* row = &w[v * kNumJoints];
    std::partial_sort(idx.begin(), idx.begin() + kMaxInfluences, idx.end(),
                      [row](int64_t a, int64_t b) { return row[a] > row[b]; });
    double total = 0;
    for (int k = 0; k < kMaxInfluences; ++k) total += row[idx[k]];
    for (int k = 0; k < kMaxInfluences; ++k) {
      op[v * kNumJoints + idx[k]] = static_cast<float>(row[idx[k]] / total);
    }
  }
  return out;
}

// ---- shape blend shapes ---------------------------------------------------------------------

// The segment each joint's bone spans (its main child, or a short stub at the ends).
std::array<std::pair<Vec3, Vec3>, kNumJoints> bone_segments(const Figure& fig) {
  const auto& J = fig.joints();
  std::array<std::pair<Vec3, Vec3>, kNumJoints> seg;
  std::array<int, kNumJoints> child;
  child.fill(-1);
  const auto& parents = joint_parents();
  for (int j = kNumJoints - 1; j > 0; --j) child[parents[j]] = j;  // lowest-index child wins
  child[kPelvis] = kSpine1;
  child[kSpine3] = kNeck;
  child[kLeftWrist] = finger_joint(true, kMiddle, 0);
  child[kRightWrist] = finger_joint(false, kMiddle, 0);
  child[kHead] = -1;
  for (int j = 0; j < kNumJoints; ++j) {
    Vec3 end = J[j];
    if (child[j] >= 0) {
      end = J[child[j]];
    } else if (parents[j] >= 0 && j != kLeftEye && j != kRightEye) {
      end = J[j] + 0.5 * (J[j] - J[parents[j]]);  // continue the parent bone
    }
    if (j == kHead) end = J[j] + Vec3{0, 0.12, 0};
    seg[j] = {J[j], end};
  }
  return seg;
}

Vec3 closest_on_segment(Vec3 p, Vec3 a, Vec3 b) {
  const Vec3 ab = b - a;
  const double l2 = dot(ab, ab);
  const double t = l2 > 0 ? std::clamp(dot(p - a, ab) / l2, 0.0, 1.0) : 0.0;
  return a + t * ab;
}

double girth_factor(int joint) {
  switch (joint) {
    case kHead:
    case kJaw:
      return 0.25;
    case kNeck:
      return 0.6;
    case kLeftEye:
    case kRightEye:
      return 0.0;
    case kLeftAnkle:
    case kRightAnkle:
    case kLeftFoot:
    case kRightFoot:
      return 0.3;
    case kLeftWrist:
    case kRightWrist:
      return 0.3;
    default:
      return joint >= kLeftHandFirst ? 0.3 : 1.0;
  }
}

bool in_chain(int joint, int root) {
  const auto& parents = joint_parents();
  for (int j = joint; j >= 0; j = static_cast<int>(parents[j])) {
    if (j == root) return true;
  }
  return false;
}

// Sideways displacement fields x' = x + β·g(x)·m(y) for the width parameters. With g
// increasing and m ≥ 0 the map is a diffeomorphism of space for |β| < 1 / max g'm (about 2),
// so it cannot make the surface cross itself.
double shoulder_field(Vec3 p, double norm) {
  const double g = std::copysign(smoothstep((std::abs(p.x) - 0.04) / 0.14), p.x);
  const double m = smoothstep((p.y + 0.18) / 0.13) * (1 - smoothstep((p.y - 0.16) / 0.06));
  return 0.5 * kShoulderStep * g * m / norm;
}
double hip_field(Vec3 p, double norm) {
  const double g = std::copysign(smoothstep(std::abs(p.x) / 0.08), p.x);
  const double m = 1 - smoothstep((p.y + 0.30) / 0.12);
  return 0.5 * kHipStep * g * m / norm;
}

struct ShapeDirs {
  at::Tensor vertices;  // (V,3,4)
  at::Tensor joints;    // (J,3,4)
};

// Limb groups that may touch each other at rest: girth growth fades where they are close.
int limb_group(int joint) {
  if (in_chain(joint, kLeftHip)) return 1;
  if (in_chain(joint, kRightHip)) return 2;
  if (in_chain(joint, kLeftShoulder)) return 3;
  if (in_chain(joint, kRightShoulder)) return 4;
  return 0;  // trunk and head
}

// Per-vertex factor in [0, 1]: 0 where another limb group (the other leg; the trunk for an
// arm and vice versa) is within reach, so that thickening cannot push surfaces into each other.
std::vector<double> girth_clearance(const at::Tensor& vertices, const at::Tensor& faces,
                                    const at::Tensor& weights) {
  const int64_t V = vertices.size(0);
  const at::Tensor dominant = weights.argmax(1);
  std::vector<int> group(V);
  for (int64_t v = 0; v < V; ++v)
    group[v] = limb_group(static_cast<int>(dominant[v].item<int64_t>()));
  std::vector<std::vector<int64_t>> members(5);
  for (int64_t v = 0; v < V; ++v) members[group[v]].push_back(v);
  auto index_of = [&](int g) {
    return geometry::PointIndex(vertices.index_select(0, at::tensor(members[g], at::kLong)));
  };
  const int partner[5][2] = {{3, 4}, {2, -1}, {1, -1}, {0, -1}, {0, -1}};
  std::vector<double> clearance(V, 1.0);
  for (int g = 0; g < 5; ++g) {
    if (members[g].empty()) continue;
    const at::Tensor mine = vertices.index_select(0, at::tensor(members[g], at::kLong));
    for (int other : partner[g]) {
      if (other < 0 || members[other].empty()) continue;
      const at::Tensor d2 = index_of(other).knn(mine, 1).second.view({-1});
      for (size_t i = 0; i < members[g].size(); ++i) {
        const double d = std::sqrt(d2[i].item<float>());
        clearance[members[g][i]] = std::min(clearance[members[g][i]], smoothstep(d / 0.05));
      }
    }
  }
  // Smooth the factor over the surface so that the fade has no kinks.
  const geometry::VertexAdjacency adj = geometry::vertex_adjacency(faces, V);
  const int64_t* off = adj.offsets.data_ptr<int64_t>();
  const int64_t* nb = adj.neighbours.data_ptr<int64_t>();
  std::vector<double> next(V);
  for (int it = 0; it < 8; ++it) {
    for (int64_t v = 0; v < V; ++v) {
      double mean = 0;
      for (int64_t x = off[v]; x < off[v + 1]; ++x) mean += clearance[nb[x]];
      next[v] = std::min(clearance[v], 0.5 * clearance[v] + 0.5 * mean / (off[v + 1] - off[v]));
    }
    std::swap(clearance, next);
  }
  return clearance;
}

ShapeDirs shape_directions(const Figure& fig, const at::Tensor& vertices, const at::Tensor& faces,
                           const at::Tensor& weights, double floor_y, double stature) {
  const int64_t V = vertices.size(0);
  const auto& J = fig.joints();
  const auto seg = bone_segments(fig);
  const Vec3 floor_point{0.0, floor_y, J[kPelvis].z};
  const double scale = kStatureStep / stature;
  // Normalise the width fields so that the shoulder and hip joints move exactly half a step.
  const double shoulder_norm = shoulder_field(J[kLeftShoulder], 1.0) / (0.5 * kShoulderStep);
  const double hip_norm = hip_field(J[kLeftHip], 1.0) / (0.5 * kHipStep);
  at::Tensor dv = at::zeros({V, 3, kBuiltinNumBetas}, at::kDouble);
  at::Tensor dj = at::zeros({kNumJoints, 3, kBuiltinNumBetas}, at::kDouble);
  const at::Tensor vd = vertices.to(at::kDouble).contiguous();
  const at::Tensor wd = weights.to(at::kDouble).contiguous();
  const double* vp = vd.data_ptr<double>();
  const double* wp = wd.data_ptr<double>();
  auto put = [](at::Tensor& t, int64_t row, int beta, Vec3 value) {
    double* base = t.data_ptr<double>();
    base[(row * 3 + 0) * kBuiltinNumBetas + beta] = value.x;
    base[(row * 3 + 1) * kBuiltinNumBetas + beta] = value.y;
    base[(row * 3 + 2) * kBuiltinNumBetas + beta] = value.z;
  };
  for (int j = 0; j < kNumJoints; ++j) {
    put(dj, j, 0, scale * (J[j] - floor_point));
    put(dj, j, 2, {shoulder_field(J[j], shoulder_norm), 0, 0});
    put(dj, j, 3, {hip_field(J[j], hip_norm), 0, 0});
  }
  const std::vector<double> clearance = girth_clearance(vertices, faces, weights);
  for (int64_t v = 0; v < V; ++v) {
    const Vec3 p{vp[3 * v], vp[3 * v + 1], vp[3 * v + 2]};
    Vec3 girth{};
    for (int j = 0; j < kNumJoints; ++j) {
      const double w = wp[v * kNumJoints + j];
      if (w == 0) continue;
      const Vec3 c = closest_on_segment(p, seg[j].first, seg[j].second);
      girth = girth + (w * girth_factor(j) * kGirthStep * clearance[v]) * (p - c);
    }
    put(dv, v, 0, scale * (p - floor_point));
    put(dv, v, 1, girth);
    put(dv, v, 2, {shoulder_field(p, shoulder_norm), 0, 0});
    put(dv, v, 3, {hip_field(p, hip_norm), 0, 0});
  }
  return {dv.to(at::kFloat), dj.to(at::kFloat)};
}

// ---- pose correctives -------------------------------------------------------------------------

// Linear blend skinning shrinks the skin where two bones blend: with weights 1−w and w on
// transforms that differ by a rotation R about axis a, the offset r from the joint loses the
// factor |(1−w) + w e^{iθ}| in the plane normal to a. The symmetric part of R − I is
// (1 − cos θ)(a aᵀ − I), linear in R like SMPL-X's pose blend shapes, so the corrective
// d = −α · 4w(1−w) · sym(R − I) · r pushes that offset back out (α ≈ 0.4 restores it at 90°).
at::Tensor pose_correctives(const Figure& fig, const at::Tensor& vertices,
                            const at::Tensor& weights) {
  const int64_t V = vertices.size(0);
  const auto& J = fig.joints();
  const at::Tensor vd = vertices.to(at::kDouble).contiguous();
  const at::Tensor wd = weights.to(at::kDouble).contiguous();
  const double* vp = vd.data_ptr<double>();
  const double* wp = wd.data_ptr<double>();
  std::vector<int64_t> rows, cols;
  std::vector<float> values;
  for (int j = 1; j < kNumJoints; ++j) {
    std::vector<int> subtree;
    for (int k = 0; k < kNumJoints; ++k) {
      if (in_chain(k, j)) subtree.push_back(k);
    }
    for (int64_t v = 0; v < V; ++v) {
      double w = 0;
      for (int k : subtree) w += wp[v * kNumJoints + k];
      const double s = 4 * w * (1 - w);
      if (s < 1e-4) continue;
      const double r[3] = {vp[3 * v] - J[j].x, vp[3 * v + 1] - J[j].y, vp[3 * v + 2] - J[j].z};
      // d_c = Σ_mn P[(m,n), c] (R − I)_mn with P = −α s ½ (δ_cm r_n + δ_cn r_m).
      for (int m = 0; m < 3; ++m) {
        for (int n = 0; n < 3; ++n) {
          const int64_t row = 9 * (j - 1) + 3 * m + n;
          for (int c = 0; c < 3; ++c) {
            const double value =
                -kCorrectiveAlpha * s * 0.5 * ((c == m ? r[n] : 0.0) + (c == n ? r[m] : 0.0));
            if (value == 0) continue;
            rows.push_back(row);
            cols.push_back(3 * v + c);
            values.push_back(static_cast<float>(value));
          }
        }
      }
    }
  }
  const at::Tensor index = at::stack({at::tensor(rows, at::kLong), at::tensor(cols, at::kLong)});
  return at::sparse_coo_tensor(index, at::tensor(values, at::kFloat), {9 * (kNumJoints - 1), 3 * V})
      .coalesce();
}

// ---- assembly -------------------------------------------------------------------------------

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

LbsData generate(const BuiltinOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  const Figure fig;
  const geometry::PlainTriMesh mesh = build_surface(fig, options.target_faces);
  const double t_mesh = seconds_since(t0);
  std::vector<float> vf;
  vf.reserve(3 * mesh.vertices.size());
  for (const Vec3& p : mesh.vertices) {
    vf.push_back(static_cast<float>(p.x));
    vf.push_back(static_cast<float>(p.y));
    vf.push_back(static_cast<float>(p.z));
  }
  std::vector<int64_t> ff;
  ff.reserve(3 * mesh.faces.size());
  for (const auto& t : mesh.faces) ff.insert(ff.end(), t.begin(), t.end());
  LbsData d;
  d.name = "builtin";
  d.v_template = at::tensor(vf, at::kFloat).view({-1, 3}).clone();
  d.faces = at::tensor(ff, at::kLong).view({-1, 3}).clone();
  const geometry::TopologyReport topo = geometry::check_topology(d.v_template, d.faces);
  if (!topo.watertight() || topo.genus() != 0) {
    throw std::runtime_error("built-in body template is not a watertight sphere: " +
                             topo.summary());
  }
  const auto t1 = std::chrono::steady_clock::now();
  d.weights = skinning_weights(fig, d.v_template, d.faces);
  const double t_weights = seconds_since(t1);
  const double top = d.v_template.select(1, 1).max().item<double>();
  const double bottom = d.v_template.select(1, 1).min().item<double>();
  const ShapeDirs dirs =
      shape_directions(fig, d.v_template, d.faces, d.weights, bottom, top - bottom);
  const auto t2 = std::chrono::steady_clock::now();
  d.posedirs = pose_correctives(fig, d.v_template, d.weights);
  const double t_rest = seconds_since(t2);
  d.shapedirs = dirs.vertices;
  d.joint_shapedirs = dirs.joints;
  d.num_betas = kBuiltinNumBetas;
  d.num_expression = 0;
  std::vector<float> jf;
  for (const Vec3& j : fig.joints()) {
    jf.push_back(static_cast<float>(j.x));
    jf.push_back(static_cast<float>(j.y));
    jf.push_back(static_cast<float>(j.z));
  }
  d.joint_template = at::tensor(jf, at::kFloat).view({kNumJoints, 3}).clone();
  d.parents = joint_parents();
  d.joint_names = joint_names();
  log_verbose("built-in body generated in ", seconds_since(t0), " s (surface ", t_mesh,
              " s, weights ", t_weights, " s, blend shapes ", t_rest, " s): ", d.v_template.size(0),
              " vertices, ", d.faces.size(0), " faces");
  return d;
}

uint64_t fingerprint(const BuiltinOptions& options) {
  builtin_cache::Fingerprint fp;
  fp.add(kGeneratorVersion);
  fp.add(options.target_faces);
  for (double c : {kGridSpacing, kStatureStep, kGirthStep, kShoulderStep, kHipStep,
                   kCorrectiveAlpha, static_cast<double>(kMaxInfluences)}) {
    fp.add(c);
  }
  const Figure fig;
  for (const Vec3& j : fig.joints()) fp.add(&j, sizeof j);
  for (const Primitive& p : fig.primitives()) {
    for (double v : {p.a.x, p.a.y, p.a.z, p.b.x, p.b.y, p.b.z, p.ra, p.rb, p.radii.x, p.radii.y,
                     p.radii.z, p.sizing, static_cast<double>(p.kind), static_cast<double>(p.bone),
                     static_cast<double>(p.group)}) {
      fp.add(v);
    }
  }
  fp.add(fig.sole_height());
  return fp.value();
}

}  // namespace

BodyModel make_builtin_body(const BuiltinOptions& options) {
  require(options.target_faces >= 2000 && options.target_faces <= 400000, "target_faces",
          "the built-in body supports 2,000 to 400,000 faces, not " +
              std::to_string(options.target_faces));
  if (!options.use_cache) return BodyModel(generate(options), "builtin");
  static std::mutex mutex;
  static std::map<int64_t, LbsData> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(options.target_faces);
  if (it == cache.end()) {
    const uint64_t key = fingerprint(options);
    const std::filesystem::path file = builtin_cache::entry_path(options.target_faces, key);
    LbsData data;
    if (!builtin_cache::load(file, key, data)) {
      data = generate(options);
      builtin_cache::store(file, key, data);
    }
    it = cache.emplace(options.target_faces, std::move(data)).first;
  }
  return BodyModel(it->second, "builtin");
}

double builtin_neutral_stature() {
  static const double stature = [] {
    const BodyModel body = make_builtin_body();
    const at::Tensor y = body.template_vertices().select(1, 1);
    return (y.max() - y.min()).item<double>();
  }();
  return stature;
}

at::Tensor builtin_betas(double stature_m, double girth, double shoulder_delta_m,
                         double hip_delta_m) {
  const double h0 = builtin_neutral_stature();
  return at::tensor({static_cast<float>((stature_m - h0) / kStatureStep),
                     static_cast<float>((girth - 1.0) / kGirthStep),
                     static_cast<float>(shoulder_delta_m / kShoulderStep),
                     static_cast<float>(hip_delta_m / kHipStep)},
                    at::kFloat);
}

}  // namespace dama::body

#include "dama/synth/body_frame.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/geometry/trimesh.h"

namespace dama::synth {
namespace {

using geometry::Vec3;

std::vector<Vec3> to_points(const at::Tensor& t) {
  const at::Tensor d = t.detach().to(at::kCPU, at::kDouble).contiguous();
  const double* p = d.data_ptr<double>();
  std::vector<Vec3> out(static_cast<std::size_t>(d.size(0)));
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
  return out;
}

// Projection of p onto the polyline `chain`: arc length (clamped at 0 before the first point,
// extrapolated past the last) and the closest point.
struct ChainPoint {
  double along = 0;
  Vec3 closest{};
  Vec3 direction{};
};

ChainPoint project_on_chain(Vec3 p, const std::vector<Vec3>& chain) {
  ChainPoint best;
  double best_d = 1e300, start = 0;
  for (std::size_t k = 0; k + 1 < chain.size(); ++k) {
    const Vec3 a = chain[k], b = chain[k + 1], ab = b - a;
    const double len = geometry::norm(ab);
    double t = geometry::dot(p - a, ab) / (len * len);
    t = std::max(t, 0.0);
    if (k + 2 < chain.size()) t = std::min(t, 1.0);
    const Vec3 q = a + t * ab;
    const double d = geometry::norm(p - q);
    if (d < best_d) {
      best_d = d;
      best.along = start + t * len;
      best.closest = q;
      best.direction = (1.0 / len) * ab;
    }
    start += len;
  }
  return best;
}

std::vector<Vec3> limb_chain(const Skeleton& sk, int a, int b, int c, double tip) {
  const Vec3 pa = sk.at(a), pb = sk.at(b), pc = sk.at(c);
  return {pa, pb, pc, pc + tip * (pc - pb)};
}

}  // namespace

BodyPart part_of_joint(int j) {
  using namespace joint;
  switch (j) {
    case kPelvis:
    case kSpine1:
    case kSpine2:
    case kSpine3:
    case kLeftCollar:
    case kRightCollar:
      return BodyPart::kTorso;
    case kNeck:
      return BodyPart::kNeck;
    case kHead:
    case 22:
    case 23:
    case 24:
      return BodyPart::kHead;
    case kLeftHip:
    case kLeftKnee:
    case kLeftAnkle:
    case kLeftFoot:
      return BodyPart::kLeftLeg;
    case kRightHip:
    case kRightKnee:
    case kRightAnkle:
    case kRightFoot:
      return BodyPart::kRightLeg;
    case kLeftShoulder:
    case kLeftElbow:
    case kLeftWrist:
      return BodyPart::kLeftArm;
    case kRightShoulder:
    case kRightElbow:
    case kRightWrist:
      return BodyPart::kRightArm;
    default:
      return j >= 25 && j < 40 ? BodyPart::kLeftArm : BodyPart::kRightArm;
  }
}

Vec3 BodyFrame::rest_centroid(int64_t f) const {
  const auto& t = faces[static_cast<std::size_t>(f)];
  return (1.0 / 3.0) * (frame[t[0]].rest + frame[t[1]].rest + frame[t[2]].rest);
}

BodyFrame make_body_frame(const BodySurface& body, int levels, int normal_smoothing) {
  require(levels >= 1, "synth", "body refinement needs at least one subdivision level");
  require(body.weights.defined() && body.weights.size(0) == body.rest_vertices.size(0) &&
              body.weights.size(1) >= 22,
          "synth", "the body needs (V,J≥22) skinning weights");
  require(body.rest_joints.defined() && body.rest_joints.size(0) >= 22, "synth",
          "the body needs at least the 22 SMPL-X body joints");
  BodyFrame out;
  at::Tensor posed = body.posed_vertices.to(at::kFloat).contiguous();
  at::Tensor rest = body.rest_vertices.to(at::kFloat).contiguous();
  at::Tensor weights = body.weights.to(at::kFloat).contiguous();
  at::Tensor faces = body.faces.to(at::kLong).contiguous();
  for (int l = 0; l < levels; ++l) {
    out.refined = geometry::subdivide_midpoint(posed, faces);
    rest = out.refined.interpolate(rest);
    weights = out.refined.interpolate(weights);
    posed = out.refined.vertices;
    faces = out.refined.faces;
  }
  out.num_vertices = posed.size(0);
  out.num_faces = faces.size(0);
  out.posed = to_points(posed);
  const std::vector<Vec3> rest_pts = to_points(rest);
  {
    const int64_t* f = faces.data_ptr<int64_t>();
    out.faces.resize(static_cast<std::size_t>(out.num_faces));
    for (int64_t i = 0; i < out.num_faces; ++i)
      out.faces[i] = {f[3 * i], f[3 * i + 1], f[3 * i + 2]};
  }
  const geometry::VertexAdjacency adj = geometry::vertex_adjacency(faces, out.num_vertices);
  out.adj_offsets.assign(adj.offsets.data_ptr<int64_t>(),
                         adj.offsets.data_ptr<int64_t>() + adj.offsets.numel());
  out.adj.assign(adj.neighbours.data_ptr<int64_t>(),
                 adj.neighbours.data_ptr<int64_t>() + adj.neighbours.numel());

  {
    std::vector<int64_t> count(out.num_vertices + 1, 0);
    for (const auto& t : out.faces) {
      for (int64_t v : t) ++count[v + 1];
    }
    for (int64_t v = 0; v < out.num_vertices; ++v) count[v + 1] += count[v];
    out.vf_offsets = count;
    out.vf.resize(static_cast<std::size_t>(count.back()));
    std::vector<int64_t> fill(count.begin(), count.end() - 1);
    for (int64_t f = 0; f < out.num_faces; ++f) {
      for (int64_t v : out.faces[f]) out.vf[fill[v]++] = f;
    }
    const geometry::FaceAdjacency fa = geometry::face_adjacency(faces);
    out.ff_offsets.assign(fa.offsets.data_ptr<int64_t>(),
                          fa.offsets.data_ptr<int64_t>() + fa.offsets.numel());
    out.ff.assign(fa.neighbours.data_ptr<int64_t>(),
                  fa.neighbours.data_ptr<int64_t>() + fa.neighbours.numel());
  }

  // Smoothed normals: umbrella averaging of the area-weighted normals.
  std::vector<Vec3> n = to_points(geometry::vertex_normals(posed, faces));
  std::vector<Vec3> next(n.size());
  for (int it = 0; it < normal_smoothing; ++it) {
    at::parallel_for(0, out.num_vertices, 4096, [&](int64_t b, int64_t e) {
      for (int64_t v = b; v < e; ++v) {
        Vec3 s = n[v];
        for (int64_t k = out.adj_offsets[v]; k < out.adj_offsets[v + 1]; ++k) s = s + n[out.adj[k]];
        next[v] = geometry::normalized(s);
      }
    });
    std::swap(n, next);
  }
  out.normal = std::move(n);
  const std::vector<Vec3> rest_normals = to_points(geometry::vertex_normals(rest, faces));

  // Skeleton landmarks.
  Skeleton& sk = out.skeleton;
  sk.joints = to_points(body.rest_joints);
  using namespace joint;
  auto dist = [&](int a, int b) { return geometry::norm(sk.at(a) - sk.at(b)); };
  sk.upper_arm = 0.5 * (dist(kLeftShoulder, kLeftElbow) + dist(kRightShoulder, kRightElbow));
  sk.arm = sk.upper_arm + 0.5 * (dist(kLeftElbow, kLeftWrist) + dist(kRightElbow, kRightWrist));
  sk.thigh = 0.5 * (dist(kLeftHip, kLeftKnee) + dist(kRightHip, kRightKnee));
  sk.leg = sk.thigh + 0.5 * (dist(kLeftKnee, kLeftAnkle) + dist(kRightKnee, kRightAnkle));
  const Vec3 pelvis = sk.at(kPelvis);
  sk.top_y = -1e300;
  sk.bottom_y = 1e300;
  sk.crotch_y = pelvis.y;
  const double knee_y = 0.5 * (sk.at(kLeftKnee).y + sk.at(kRightKnee).y);
  double crotch = 1e300;
  for (const Vec3& p : rest_pts) {
    sk.top_y = std::max(sk.top_y, p.y);
    sk.bottom_y = std::min(sk.bottom_y, p.y);
    if (std::abs(p.x - pelvis.x) < 0.015 && p.y < pelvis.y && p.y > knee_y)
      crotch = std::min(crotch, p.y);
  }
  if (crotch < 1e300) sk.crotch_y = crotch;
  sk.hip_y = 0.5 * (sk.at(kLeftHip).y + sk.at(kRightHip).y);

  // Per-vertex part and coordinates.
  const std::vector<std::vector<Vec3>> chains = {
      limb_chain(sk, kLeftShoulder, kLeftElbow, kLeftWrist, 0.6),
      limb_chain(sk, kRightShoulder, kRightElbow, kRightWrist, 0.6),
      limb_chain(sk, kLeftHip, kLeftKnee, kLeftAnkle, 0.5),
      limb_chain(sk, kRightHip, kRightKnee, kRightAnkle, 0.5)};
  const int64_t J = weights.size(1);
  const float* W = weights.data_ptr<float>();
  out.frame.resize(static_cast<std::size_t>(out.num_vertices));
  at::parallel_for(0, out.num_vertices, 2048, [&](int64_t b, int64_t e) {
    for (int64_t v = b; v < e; ++v) {
      double group[kNumBodyParts] = {0};
      for (int64_t j = 0; j < J; ++j)
        group[static_cast<int>(part_of_joint(static_cast<int>(j)))] += W[v * J + j];
      const int best = static_cast<int>(std::max_element(group, group + kNumBodyParts) - group);
      VertexFrame& fr = out.frame[v];
      fr.part = static_cast<BodyPart>(best);
      fr.rest = rest_pts[v];
      fr.rest_normal = rest_normals[v];
      const Vec3 p = fr.rest;
      int limb = -1;
      switch (fr.part) {
        case BodyPart::kLeftArm:
          limb = 0;
          break;
        case BodyPart::kRightArm:
          limb = 1;
          break;
        case BodyPart::kLeftLeg:
          limb = 2;
          break;
        case BodyPart::kRightLeg:
          limb = 3;
          break;
        default:
          break;
      }
      if (limb >= 0) {
        const ChainPoint cp = project_on_chain(p, chains[limb]);
        fr.along = cp.along;
        fr.radial = p - cp.closest;
        Vec3 u = Vec3{0, 0, 1} - geometry::dot(Vec3{0, 0, 1}, cp.direction) * cp.direction;
        u = geometry::normalized(u);
        const Vec3 w = geometry::cross(cp.direction, u);
        fr.around = std::atan2(geometry::dot(fr.radial, w), geometry::dot(fr.radial, u));
      } else {
        const Vec3 c = fr.part == BodyPart::kTorso  ? pelvis
                       : fr.part == BodyPart::kNeck ? sk.at(kNeck)
                                                    : sk.at(kHead);
        fr.along = p.y - pelvis.y;
        fr.radial = {p.x - c.x, 0, p.z - c.z};
        fr.around = std::atan2(p.x - c.x, p.z - c.z);
      }
    }
  });
  return out;
}

}  // namespace dama::synth

#include "dama/synth/garments.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "dama/core/error.h"
#include "dama/core/log.h"

namespace dama::synth {
namespace {

using geometry::Vec3;

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Stack compression per vertex from the clearance: min(1, use·c / max offset), then eroded and
// smoothed so that the compression sets in gradually.
std::vector<float> stack_scale(const BodyFrame& body, const std::vector<GarmentRegion>& regions,
                               const std::vector<float>& clearance, double use) {
  const int64_t V = body.num_vertices;
  std::vector<float> scale(static_cast<std::size_t>(V), 1.f);
  for (int64_t v = 0; v < V; ++v) {
    float top = 0;
    for (const auto& r : regions) {
      if (r.vertex_in[v]) top = std::max(top, r.offset[v]);
    }
    if (top > 0) scale[v] = std::min(1.f, static_cast<float>(use) * clearance[v] / top);
  }
  std::vector<float> next(scale.size());
  for (int it = 0; it < 2; ++it) {  // erode
    for (int64_t v = 0; v < V; ++v) {
      float m = scale[v];
      for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k)
        m = std::min(m, scale[body.adj[k]]);
      next[v] = m;
    }
    scale.swap(next);
  }
  for (int it = 0; it < 3; ++it) {  // smooth, never above the eroded value
    for (int64_t v = 0; v < V; ++v) {
      double s = scale[v];
      int n = 1;
      for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k)
        s += scale[body.adj[k]], ++n;
      next[v] = std::min(scale[v], static_cast<float>(s / n));
    }
    scale.swap(next);
  }
  return scale;
}

// Raises a garment's offsets around flagged body vertices (and `rings` rings around them).
void raise_around(const BodyFrame& body, const std::vector<std::uint8_t>& flagged,
                  GarmentRegion& region, float amount, int rings) {
  std::vector<std::uint8_t> mark = flagged;
  for (int r = 0; r < rings; ++r) {
    std::vector<std::uint8_t> next = mark;
    for (int64_t v = 0; v < body.num_vertices; ++v) {
      if (!mark[v]) continue;
      for (int64_t k = body.adj_offsets[v]; k < body.adj_offsets[v + 1]; ++k) next[body.adj[k]] = 1;
    }
    mark.swap(next);
  }
  for (int64_t v = 0; v < body.num_vertices; ++v) {
    if (mark[v] && region.vertex_in[v]) region.offset[v] += amount;
  }
}

at::Tensor to_tensor(const std::vector<Rgb>& colors) {
  at::Tensor t = at::empty({static_cast<int64_t>(colors.size()), 3}, at::kFloat);
  float* p = t.data_ptr<float>();
  for (std::size_t i = 0; i < colors.size(); ++i) {
    for (int k = 0; k < 3; ++k) p[3 * i + k] = static_cast<float>(colors[i][k]);
  }
  return t;
}

at::Tensor garment_colors(const BodyFrame& body, const GarmentRegion& region,
                          const GarmentMesh& g) {
  const PatternSampler sampler(g.spec.pattern);
  std::vector<Rgb> colors(g.base_vertex.size());
  for (std::size_t i = 0; i < colors.size(); ++i) {
    const int64_t v = g.base_vertex[i];
    colors[i] = sampler(pattern_coords(body, region, v));
    if (g.spec.kind == GarmentKind::kShoes) {
      // Soles and toe caps in the accent colour.
      const double sole = smoothstep(-0.45, -0.7, body.frame[v].rest_normal.y);
      for (int k = 0; k < 3; ++k) colors[i][k] += sole * (g.spec.pattern.accent[k] - colors[i][k]);
    }
  }
  return to_tensor(colors);
}

// Skin with a little low-frequency variation, darker lips, eyes and brows on the face.
at::Tensor skin_colors(const BodyFrame& body, const SubjectSpec& subject) {
  const GradientNoise noise(subject.seed * 7919 + static_cast<std::uint64_t>(subject.id) + 1);
  const Skeleton& sk = body.skeleton;
  const bool has_eyes = sk.joints.size() > 24;
  const Vec3 le = has_eyes ? sk.at(23) : sk.at(joint::kHead) + Vec3{0.03, 0.06, 0.08};
  const Vec3 re = has_eyes ? sk.at(24) : sk.at(joint::kHead) + Vec3{-0.03, 0.06, 0.08};
  const Vec3 head = sk.at(joint::kHead);
  std::vector<Rgb> colors(static_cast<std::size_t>(body.num_vertices));
  for (int64_t v = 0; v < body.num_vertices; ++v) {
    const VertexFrame& fr = body.frame[v];
    const double n = noise.fractal((1.0 / 0.15) * fr.rest, 3);
    Rgb c = subject.skin;
    for (double& ch : c) ch = std::clamp(ch * (1.0 + 0.05 * n), 0.0, 1.0);
    if (fr.part == BodyPart::kHead && fr.rest_normal.z > 0.3) {
      const Vec3 p = fr.rest;
      const double eye_y = 0.5 * (le.y + re.y);
      auto ellipse = [&](Vec3 centre, double rx, double ry) {
        const double dx = (p.x - centre.x) / rx, dy = (p.y - centre.y) / ry;
        return 1.0 - smoothstep(0.6, 1.0, dx * dx + dy * dy);
      };
      const double eyes = std::max(ellipse(le, 0.014, 0.008), ellipse(re, 0.014, 0.008));
      const double brows = std::max(ellipse(le + Vec3{0, 0.02, 0}, 0.02, 0.005),
                                    ellipse(re + Vec3{0, 0.02, 0}, 0.02, 0.005));
      const double mouth_y = head.y + 0.35 * (eye_y - head.y) - 0.0;
      const double lips = ellipse(Vec3{head.x, mouth_y, 0}, 0.024, 0.007);
      const Rgb dark{0.12, 0.09, 0.08}, lip{c[0] * 0.8, c[1] * 0.55, c[2] * 0.55};
      for (int k = 0; k < 3; ++k) {
        c[k] += lips * (lip[k] - c[k]);
        c[k] += std::max(eyes, 0.7 * brows) * (dark[k] - c[k]);
      }
    }
    colors[v] = c;
  }
  return to_tensor(colors);
}

}  // namespace

DressedAvatar dress_body(const BodySurface& body, const SubjectSpec& subject,
                         const DressOptions& options) {
  const std::string source = "subject " + std::to_string(subject.id);
  DressedAvatar out;
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&t0](const char* what) {
    const auto t1 = std::chrono::steady_clock::now();
    log_verbose("dress: ", what, " ", std::chrono::duration<double>(t1 - t0).count(), " s");
    t0 = t1;
  };
  out.body = make_body_frame(body, options.levels);
  lap("body frame");
  BodyFrame& frame = out.body;
  out.body_vertices = frame.refined.vertices;
  out.body_faces = frame.refined.faces;

  std::vector<GarmentRegion> regions;
  for (const auto& spec : subject.garments) regions.push_back(make_region(frame, spec));
  lap("regions");
  enforce_ordering(frame, regions, options.layer_gap, 3, options.bridge_iterations);
  lap("ordering and bridging");

  const geometry::MeshDistance body_distance(body.posed_vertices, body.faces);
  std::vector<std::uint8_t> needed(static_cast<std::size_t>(frame.num_vertices), 0);
  for (const auto& r : regions) {
    for (int64_t v = 0; v < frame.num_vertices; ++v) needed[v] |= r.vertex_in[v];
  }
  const std::vector<float> clearance =
      normal_clearance(frame, body_distance, needed, options.max_clearance, 0.003);
  const std::vector<float> scale = stack_scale(frame, regions, clearance, options.clearance_use);
  lap("clearance");
  for (int round = 0;; ++round) {
    out.garments.clear();
    for (const auto& r : regions) {
      out.garments.push_back(
          build_garment_mesh(frame, body_distance, r, scale, options.projection_iterations));
    }
    lap("garment meshes");
    out.check = check_layering(frame, body_distance, body.posed_vertices, body.faces, out.garments,
                               options.min_gap);
    lap("checks");
    log_verbose(source, " layering round ", round, ": ", out.check.summary());
    if (out.check.ok()) {
      out.repairs = round;
      break;
    }
    if (round >= options.max_repairs) {
      if (!options.strict) {
        log_warn(source, ": garments still intersect: ", out.check.summary());
        out.repairs = round;
        break;
      }
      throw Error(source, "garments still intersect after " + std::to_string(round) +
                              " repair rounds: " + out.check.summary());
    }
    for (std::size_t i = 0; i < out.garments.size(); ++i) {
      std::vector<std::uint8_t> flagged(static_cast<std::size_t>(frame.num_vertices), 0);
      for (std::size_t k = 0; k < out.check.bad[i].size(); ++k) {
        if (out.check.bad[i][k]) flagged[out.garments[i].base_vertex[k]] = 1;
      }
      raise_around(frame, flagged, regions[i], static_cast<float>(options.repair_raise), 2);
    }
    enforce_ordering(frame, regions, options.layer_gap, 3, 0);
  }

  out.covered.assign(static_cast<std::size_t>(frame.num_faces), 0);
  for (const auto& r : regions) {
    for (int64_t f = 0; f < frame.num_faces; ++f) out.covered[f] |= r.face_in[f];
  }
  out.body_colors = skin_colors(frame, subject);
  for (std::size_t i = 0; i < out.garments.size(); ++i) {
    out.garment_colors.push_back(garment_colors(frame, regions[i], out.garments[i]));
  }
  return out;
}

}  // namespace dama::synth

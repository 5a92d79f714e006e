#include "dama/model/anchored.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <cmath>

#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/small_vectors.h"
#include "dama/model/fused_anchor.h"

namespace dama::model {

MeanParam mean_param_from_string(const std::string& name, const std::string& source) {
  if (name == "positive") return MeanParam::kPositive;
  if (name == "signed") return MeanParam::kSigned;
  if (name == "free") return MeanParam::kFree;
  throw Error(source, "unknown mean parameterisation '" + name + "' (positive, signed, free)");
}

std::string to_string(MeanParam param) {
  switch (param) {
    case MeanParam::kPositive:
      return "positive";
    case MeanParam::kSigned:
      return "signed";
    case MeanParam::kFree:
      return "free";
  }
  return "?";
}

namespace {

at::Tensor corner(const AnchoredGaussians& g, const AnchorSurface& s, const at::Tensor& per_vertex,
                  int k) {
  const auto vid = s.faces.index_select(0, g.face_id).select(1, k);
  return per_vertex.index_select(0, vid);  // (N,3)
}

at::Tensor weighted_corners(const AnchoredGaussians& g, const AnchorSurface& s,
                            const at::Tensor& per_vertex) {
  const auto b = barycentrics(g);
  return b.select(1, 0).unsqueeze(1) * corner(g, s, per_vertex, 0) +
         b.select(1, 1).unsqueeze(1) * corner(g, s, per_vertex, 1) +
         b.select(1, 2).unsqueeze(1) * corner(g, s, per_vertex, 2);
}

// (N,3) unit normals of the Gaussians' faces: the third axis of the face frames.
at::Tensor face_normals_of(const AnchoredGaussians& g, const AnchorSurface& s) {
  return geometry::quat_rotate(s.face_quats.index_select(0, g.face_id),
                               at::tensor({0.f, 0.f, 1.f}, s.face_quats.options()));
}

at::Tensor base_offset(const AnchoredGaussians& g) {
  return g.offset_base.defined() ? g.offset_base : at::zeros_like(g.offset_raw);
}

}  // namespace

at::Tensor barycentrics(const AnchoredGaussians& g) {
  return at::softmax(g.bary_logits, 1);
}

at::Tensor offsets(const AnchoredGaussians& g, const AnchorSurface& s) {
  switch (g.mean_param) {
    case MeanParam::kPositive:
      return s.delta_min.index_select(0, g.face_id) + at::softplus(g.offset_raw) + base_offset(g);
    case MeanParam::kSigned:
      return g.offset_raw + base_offset(g);
    case MeanParam::kFree: {
      // Height of the free mean above its face's plane.
      return ((means(g, s) - surface_points(g, s)) * face_normals_of(g, s)).sum(1);
    }
  }
  return {};
}

namespace {

at::Tensor on(const at::Tensor& t, at::Device device) {
  return t.defined() ? t.to(device) : t;
}

at::Tensor detached_on(const at::Tensor& t, at::Device device) {
  return t.defined() ? t.detach().to(device) : t;
}

// `f` applied to each tensor of `g` (undefined ones included).
template <class F>
AnchoredGaussians map_tensors(const AnchoredGaussians& g, F f) {
  AnchoredGaussians out;
  out.mean_param = g.mean_param;
  out.face_id = f(g.face_id);
  out.bary_logits = f(g.bary_logits);
  out.offset_raw = f(g.offset_raw);
  out.offset_base = f(g.offset_base);
  out.local_xyz = f(g.local_xyz);
  out.rot_rel = f(g.rot_rel);
  out.log_scale = f(g.log_scale);
  out.opacity_logit = f(g.opacity_logit);
  out.features = f(g.features);
  return out;
}

}  // namespace

AnchorSurface to_device(const AnchorSurface& s, at::Device device) {
  return {on(s.vertices, device),   on(s.faces, device),        on(s.vertex_normals, device),
          on(s.face_quats, device), on(s.face_centres, device), on(s.delta_min, device)};
}

AnchoredGaussians to_device(const AnchoredGaussians& g, at::Device device) {
  return map_tensors(g, [&](const at::Tensor& t) { return detached_on(t, device); });
}

GaussianGeometry to_device(const GaussianGeometry& g, at::Device device) {
  return {detached_on(g.means, device), detached_on(g.quats, device), detached_on(g.scales, device),
          detached_on(g.opacities, device)};
}

AnchoredGaussians select_gaussians(const AnchoredGaussians& g, const at::Tensor& idx) {
  return map_tensors(g, [&](const at::Tensor& t) {
    return t.defined() ? t.detach().index_select(0, idx).clone() : t;
  });
}

at::Tensor surface_points_ops(const AnchoredGaussians& g, const AnchorSurface& s) {
  return weighted_corners(g, s, s.vertices);
}

at::Tensor surface_points(const AnchoredGaussians& g, const AnchorSurface& s) {
  return fusable(g, s) ? fused_anchor(g, s, false)[0] : surface_points_ops(g, s);
}

at::Tensor interpolated_normals(const AnchoredGaussians& g, const AnchorSurface& s) {
  const auto n = geometry::unit_vectors(weighted_corners(g, s, s.vertex_normals), 1e-12);
  // On a folded face (a crease the pose presses shut, a sliver at the crotch) the corners'
  // normals can nearly cancel, and their blend runs along the face or under it: no offset would
  // lift such a Gaussian off the body. Those are tilted towards the face normal.
  const auto face_n = face_normals_of(g, s);
  const auto elevation = (n * face_n).sum(1, true);
  const auto low = elevation < kMinNormalElevation;
  if (!low.any().item<bool>()) return n;
  const auto tilted = geometry::unit_vectors(n + (kMinNormalElevation - elevation) * face_n, 1e-12);
  return at::where(low, tilted, n);
}

namespace {

at::Tensor means_ops(const AnchoredGaussians& g, const AnchorSurface& s) {
  if (g.mean_param == MeanParam::kFree) {
    require(g.local_xyz.defined(), "AnchoredGaussians", "free parameterisation needs local_xyz");
    const auto q = s.face_quats.index_select(0, g.face_id);
    return s.face_centres.index_select(0, g.face_id) + geometry::quat_rotate(q, g.local_xyz);
  }
  return surface_points_ops(g, s) + offsets(g, s).unsqueeze(1) * interpolated_normals(g, s);
}

at::Tensor rotations_ops(const AnchoredGaussians& g, const AnchorSurface& s) {
  return geometry::quat_multiply(s.face_quats.index_select(0, g.face_id),
                                 geometry::quat_normalize(g.rot_rel));
}

}  // namespace

at::Tensor means(const AnchoredGaussians& g, const AnchorSurface& s) {
  return fusable(g, s) ? fused_anchor(g, s, true)[0] : means_ops(g, s);
}

at::Tensor rotations(const AnchoredGaussians& g, const AnchorSurface& s) {
  return fusable(g, s) ? fused_anchor(g, s, true)[1] : rotations_ops(g, s);
}

GaussianGeometry to_world_ops(const AnchoredGaussians& g, const AnchorSurface& s) {
  return {means_ops(g, s), rotations_ops(g, s), at::exp(g.log_scale), at::sigmoid(g.opacity_logit)};
}

GaussianGeometry to_world(const AnchoredGaussians& g, const AnchorSurface& s) {
  if (!fusable(g, s)) return to_world_ops(g, s);
  const auto [m, q] = fused_anchor(g, s, true);
  return {m, q, at::exp(g.log_scale), at::sigmoid(g.opacity_logit)};
}

at::Tensor& raise_face_maximum(at::Tensor& top, const at::Tensor& face_id,
                               const at::Tensor& values) {
  require(top.scalar_type() == at::kFloat && top.is_contiguous() && top.is_cpu(),
          "raise_face_maximum", "top must be a contiguous float32 tensor on the CPU");
  const at::Tensor ids = face_id.to(at::kCPU, at::kLong).contiguous();
  const at::Tensor v = values.detach().to(at::kCPU, at::kFloat).contiguous();
  float* t = top.data_ptr<float>();
  const std::int64_t* f = ids.data_ptr<std::int64_t>();
  const float* x = v.data_ptr<float>();
  for (std::int64_t i = 0; i < ids.numel(); ++i) t[f[i]] = std::max(t[f[i]], x[i]);
  return top;
}

GaussianGeometry face_surfels(const AnchorSurface& s, const at::Tensor& face_half_extents) {
  return {s.face_centres, s.face_quats, face_half_extents,
          at::full({s.faces.size(0)}, 0.999f, s.face_centres.options())};
}

at::Tensor copy_barycentrics(int copies) {
  require(copies >= 1, "copies_per_face", "must be at least 1");
  if (copies == 1) return at::full({1, 3}, 1.0f / 3.0f);
  // Points of a rank-1 lattice (golden-ratio sequence) folded into the triangle and pulled
  // towards the centroid, so no copy sits on an edge and no two copies coincide.
  std::vector<float> b;
  const double phi = 0.6180339887498949;
  for (int k = 0; k < copies; ++k) {
    double u = (k + 0.5) / copies, v = std::fmod(0.5 + k * phi, 1.0);
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    const double w = 1 - u - v;
    const double shrink = 0.8;
    b.push_back(static_cast<float>(shrink * u + (1 - shrink) / 3));
    b.push_back(static_cast<float>(shrink * v + (1 - shrink) / 3));
    b.push_back(static_cast<float>(shrink * w + (1 - shrink) / 3));
  }
  return at::tensor(b).view({copies, 3});
}

AnchoredGaussians init_on_faces(const at::Tensor& face_ids, const AnchorSurface& s,
                                const at::Tensor& half_extents, const InitOptions& o) {
  const std::int64_t m = face_ids.size(0), c = o.copies_per_face, n = m * c;
  const auto opts = s.vertices.options();
  AnchoredGaussians g;
  g.mean_param = MeanParam::kPositive;
  g.face_id = face_ids.to(at::kLong).repeat_interleave(c);
  g.bary_logits = at::log(copy_barycentrics(static_cast<int>(c))).repeat({m, 1}).to(opts);
  g.offset_raw = at::full({n}, o.initial_offset_raw, opts);
  g.offset_base = at::zeros({n}, opts);
  g.rot_rel = at::zeros({n, 4}, opts);
  g.rot_rel.select(1, 0).fill_(1.0f);
  g.log_scale = at::log((half_extents.index_select(0, g.face_id) * o.scale_factor).clamp_min(1e-6));
  g.opacity_logit = at::full({n}, std::log(o.opacity / (1 - o.opacity)), opts);
  g.features = at::full({n, o.feature_channels}, o.feature_value, opts);
  return o.mean_param == MeanParam::kPositive ? g : convert_mean_param(g, s, o.mean_param);
}

void set_offsets(AnchoredGaussians& g, const AnchorSurface& s, const at::Tensor& heights) {
  at::NoGradGuard no_grad;
  const auto h = heights.to(at::kFloat);
  switch (g.mean_param) {
    case MeanParam::kPositive: {
      const auto free = (h - s.delta_min.index_select(0, g.face_id) - base_offset(g))
                            .clamp_min(static_cast<float>(std::log1p(std::exp(-10.0))));
      g.offset_raw = at::log(at::expm1(free));  // softplus⁻¹
      return;
    }
    case MeanParam::kSigned:
      g.offset_raw = h - base_offset(g);
      return;
    case MeanParam::kFree: {
      const auto lift = (h - offsets(g, s)).unsqueeze(1);
      const auto up = at::tensor({0.f, 0.f, 1.f}, g.local_xyz.options()).view({1, 3});
      g.local_xyz = g.local_xyz + lift * up;
      return;
    }
  }
}

AnchoredGaussians convert_mean_param(const AnchoredGaussians& g, const AnchorSurface& s,
                                     MeanParam target) {
  require(g.mean_param != MeanParam::kFree || target == MeanParam::kFree, "convert_mean_param",
          "a free parameterisation cannot be turned back into an anchored one");
  AnchoredGaussians out = g;
  out.mean_param = target;
  at::NoGradGuard no_grad;
  if (target == MeanParam::kSigned) {
    out.offset_raw = offsets(g, s) - base_offset(g);
  } else if (target == MeanParam::kFree) {
    const auto q = s.face_quats.index_select(0, g.face_id);
    out.local_xyz = geometry::quat_rotate(geometry::quat_conjugate(q),
                                          means(g, s) - s.face_centres.index_select(0, g.face_id));
  }
  return out;
}

}  // namespace dama::model

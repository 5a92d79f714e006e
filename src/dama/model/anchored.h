#pragma once
// Body-anchored 2D Gaussians (DAMA §3.1): each Gaussian is bound to one face of the (subdivided)
// body mesh by barycentric coordinates b = softmax(bary_logits) and a normal offset δ:
//   μ = Σ_k b_k v_k + δ · normalize(Σ_k b_k n_k),   q = q_face ⊗ normalize(q_rel),
// with δ = δ_min(face) + softplus(offset_raw) + offset_base > 0 in the default `positive`
// parameterisation. δ_min keeps every Gaussian outside the body (see min_offset.h) and
// offset_base stacks a layer on top of the layers below it on the same face.
// Everything here is plain differentiable libtorch ops.
#include <ATen/core/Tensor.h>

#include <string>

namespace dama::model {

// The paper's Table 3 ablation: barycentric + positive offset (ours), barycentric + signed offset,
// or a free position per Gaussian (stored in its face's frame, so it still follows the body).
enum class MeanParam { kPositive, kSigned, kFree };
MeanParam mean_param_from_string(
    const std::string& name,
    const std::string& source = "--mean-param");  // "positive" | "signed" | "free"
std::string to_string(MeanParam param);

// The posed body surface the Gaussians are anchored to.
struct AnchorSurface {
  at::Tensor vertices;        // (V,3) float32 posed vertices
  at::Tensor faces;           // (F,3) int64
  at::Tensor vertex_normals;  // (V,3) float32 unit, area-weighted
  at::Tensor face_quats;    // (F,4) float32 face frames (w,x,y,z): axes [t, n×t, n], t ∥ v1−v0
  at::Tensor face_centres;  // (F,3) float32 centroids
  at::Tensor delta_min;     // (F) float32 ≥ 0 smallest offset that stays outside the body
};

struct AnchoredGaussians {
  MeanParam mean_param = MeanParam::kPositive;
  at::Tensor face_id;      // (N) int64
  at::Tensor bary_logits;  // (N,3) float32
  at::Tensor offset_raw;   // (N) float32: softplus argument (positive), δ itself (signed)
  at::Tensor offset_base;  // (N) float32 stacking base δ_prev, not optimised (zeros when unset)
  at::Tensor
      local_xyz;       // (N,3) float32, free mode only: position in the face frame about its centre
  at::Tensor rot_rel;  // (N,4) float32 (w,x,y,z) rotation relative to the face frame
  at::Tensor log_scale;      // (N,2) float32
  at::Tensor opacity_logit;  // (N) float32
  at::Tensor features;       // (N,C) float32: colours (SH degree 0) or label logits

  std::int64_t size() const { return face_id.defined() ? face_id.size(0) : 0; }
};

// World-space geometry of the Gaussians.
struct GaussianGeometry {
  at::Tensor means;      // (N,3)
  at::Tensor quats;      // (N,4) (w,x,y,z), unit
  at::Tensor scales;     // (N,2)
  at::Tensor opacities;  // (N)
};

// The same tensors on `device` (themselves where they are there already). The surface keeps its
// autograd graph (a posed body whose pose is optimised on another device); the Gaussians come
// detached, ready to be an optimiser's leaves there.
AnchorSurface to_device(const AnchorSurface& surface, at::Device device);
AnchoredGaussians to_device(const AnchoredGaussians& g, at::Device device);
GaussianGeometry to_device(const GaussianGeometry& g, at::Device device);  // detached

// The Gaussians at idx ((K) int64), every tensor copied and detached.
AnchoredGaussians select_gaussians(const AnchoredGaussians& g, const at::Tensor& idx);

at::Tensor barycentrics(const AnchoredGaussians& g);                            // (N,3)
at::Tensor offsets(const AnchoredGaussians& g, const AnchorSurface& surface);   // (N) total δ
at::Tensor surface_points(const AnchoredGaussians& g, const AnchorSurface& s);  // (N,3) Σ b v
// (N,3) unit: normalize(Σ b_k n_k), tilted towards the face normal n_f where its elevation
// n·n_f falls below kMinNormalElevation (folded faces), to at least 0.98 × that value.
at::Tensor interpolated_normals(const AnchoredGaussians& g, const AnchorSurface& s);
constexpr float kMinNormalElevation = 0.2f;                                      // cos 78.5°
at::Tensor means(const AnchoredGaussians& g, const AnchorSurface& surface);      // (N,3)
at::Tensor rotations(const AnchoredGaussians& g, const AnchorSurface& surface);  // (N,4)
GaussianGeometry to_world(const AnchoredGaussians& g, const AnchorSurface& surface);
// surface_points, means, rotations and to_world run the fused kernels of model/fused_anchor.h
// where they can (fusable()); these are the same maps in libtorch ops (autograd): their
// reference, and the path for a surface that needs gradients (a body pose being optimised).
at::Tensor surface_points_ops(const AnchoredGaussians& g, const AnchorSurface& s);
GaussianGeometry to_world_ops(const AnchoredGaussians& g, const AnchorSurface& surface);

// The body's own surfels: one per face, centred in the face's plane at its centroid, in the face
// frame, scales = face_half_extents (F,2), opacity 0.999. Not optimised.
GaussianGeometry face_surfels(const AnchorSurface& surface, const at::Tensor& face_half_extents);

// top (F) float32, face_id (N) int64, values (N) float32: top[f] ← max(top[f], values of face f).
// In place; returns top.
at::Tensor& raise_face_maximum(at::Tensor& top, const at::Tensor& face_id,
                               const at::Tensor& values);

struct InitOptions {
  MeanParam mean_param = MeanParam::kPositive;
  int copies_per_face = 1;           // > 1: distinct barycentric starting points per copy
  float initial_offset_raw = -10.f;  // softplus(−10) ≈ 4.5e-5 m
  float opacity = 0.999f;
  float scale_factor = 1.f;  // × the face's half extents
  int feature_channels = 3;
  float feature_value = 0.f;
};

// One Gaussian (or `copies_per_face`) per listed face, lying in its face's plane.
// face_ids: (M) int64; face_half_extents: (F,2) scales covering each face.
AnchoredGaussians init_on_faces(const at::Tensor& face_ids, const AnchorSurface& surface,
                                const at::Tensor& face_half_extents, const InitOptions& options);

// The barycentric starting point of copy k of `copies` (all strictly inside the triangle, the
// centroid for copies = 1): (copies,3) float32.
at::Tensor copy_barycentrics(int copies);

// Moves each Gaussian along its normal so that offsets(g, surface) = heights (N) where the
// parameterisation can reach it (positive: at least δ_min + offset_base + softplus(−10)).
// Barycentrics, rotations and the rest are kept. In place.
void set_offsets(AnchoredGaussians& g, const AnchorSurface& surface, const at::Tensor& heights);

// Re-expresses the Gaussians in another parameterisation with the same world means
// (free: local_xyz from the current means; signed: δ = current offset). Not for free → anchored.
AnchoredGaussians convert_mean_param(const AnchoredGaussians& g, const AnchorSurface& surface,
                                     MeanParam target);

}  // namespace dama::model

// The autograd boundary of the anchor kernels: contiguous inputs, outputs and gradients as
// tensors, the kernels of the tensors' device.
#include "dama/model/fused_anchor.h"

#include <c10/core/DeviceGuard.h>
#include <torch/torch.h>

#include "dama/core/error.h"
#include "dama/model/kernels/anchor_math.h"
#include "dama/render/backends.h"
#include "dama/render/cpu/parallel.h"
#ifdef DAMA_WITH_CUDA_KERNELS
#include "dama/model/cuda/anchor_cuda.h"
#endif

namespace dama::model {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The constants of one map, contiguous.
struct Constants {
  at::Tensor face_id, faces, vertices, vertex_normals, face_quats, delta_min, offset_base;
  bool lifted = true;
  bool positive = true;
};

template <typename S>
S* ptr(const at::Tensor& t) {  // null for an undefined or empty tensor
  return t.defined() && t.numel() > 0 ? t.data_ptr<S>() : nullptr;
}

template <typename S>
kernels::AnchorInputs<S> inputs(const Constants& c, const at::Tensor& bary_logits,
                                const at::Tensor& offset_raw, const at::Tensor& rot_rel) {
  kernels::AnchorInputs<S> in{};
  in.face_id = c.face_id.data_ptr<int64_t>();
  in.bary_logits = bary_logits.data_ptr<S>();
  in.faces = c.faces.data_ptr<int64_t>();
  in.vertices = c.vertices.data_ptr<S>();
  in.count = c.face_id.size(0);
  in.lifted = c.lifted;
  in.positive = c.positive;
  in.min_elevation = kMinNormalElevation;
  if (c.lifted) {
    in.offset_raw = offset_raw.data_ptr<S>();
    in.offset_base = ptr<S>(c.offset_base);
    in.rot_rel = rot_rel.data_ptr<S>();
    in.vertex_normals = c.vertex_normals.data_ptr<S>();
    in.face_quats = c.face_quats.data_ptr<S>();
    in.delta_min = c.positive ? c.delta_min.data_ptr<S>() : nullptr;
  }
  return in;
}

template <typename S, typename F>
void for_each_gaussian(const kernels::AnchorInputs<S>& in, const F& f) {
  render::cpu::parallel_for(0, in.count, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) f(i);
  });
}

template <typename S>
void run_forward(const kernels::AnchorInputs<S>& in, const kernels::AnchorOutputs<S>& out,
                 at::Device device) {
#ifdef DAMA_WITH_CUDA_KERNELS
  if (device.is_cuda()) return cuda::anchor_forward(in, out);
#endif
  for_each_gaussian(in, [&](int64_t i) { kernels::anchor_forward(in, i, out); });
}

template <typename S>
void run_backward(const kernels::AnchorInputs<S>& in, const kernels::AnchorGradients<S>& grads,
                  at::Device device) {
#ifdef DAMA_WITH_CUDA_KERNELS
  if (device.is_cuda()) return cuda::anchor_backward(in, grads);
#endif
  for_each_gaussian(in, [&](int64_t i) { kernels::anchor_backward(in, i, grads); });
}

void save_constants(AutogradContext* ctx, const Constants& c) {
  auto& sd = ctx->saved_data;
  sd["face_id"] = c.face_id;
  sd["faces"] = c.faces;
  sd["vertices"] = c.vertices;
  sd["lifted"] = c.lifted;
  sd["positive"] = c.positive;
  if (!c.lifted) return;
  sd["vertex_normals"] = c.vertex_normals;
  sd["face_quats"] = c.face_quats;
  if (c.delta_min.defined()) sd["delta_min"] = c.delta_min;
  if (c.offset_base.defined()) sd["offset_base"] = c.offset_base;
}

Constants saved_constants(AutogradContext* ctx) {
  auto& sd = ctx->saved_data;
  auto get = [&](const char* key) { return sd.count(key) ? sd[key].toTensor() : at::Tensor(); };
  Constants c;
  c.face_id = get("face_id");
  c.faces = get("faces");
  c.vertices = get("vertices");
  c.vertex_normals = get("vertex_normals");
  c.face_quats = get("face_quats");
  c.delta_min = get("delta_min");
  c.offset_base = get("offset_base");
  c.lifted = sd["lifted"].toBool();
  c.positive = sd["positive"].toBool();
  return c;
}

class AnchorFunction : public torch::autograd::Function<AnchorFunction> {
 public:
  // bary_logits (N,3); offset_raw (N) and rot_rel (N,4) contiguous where lifted (else empty).
  // Outputs: means or surface points (N,3), quats (N,4) (lifted; else (0,4)).
  static variable_list forward(AutogradContext* ctx, at::Tensor bary_logits, at::Tensor offset_raw,
                               at::Tensor rot_rel, const Constants& c) {
    const c10::DeviceGuard on_device(bary_logits.device());
    const int64_t n = c.face_id.size(0);
    const auto opts = bary_logits.options();
    at::Tensor means = at::empty({n, 3}, opts), quats = at::empty({c.lifted ? n : 0, 4}, opts);
    AT_DISPATCH_FLOATING_TYPES(bary_logits.scalar_type(), "anchor_forward", [&] {
      run_forward(
          inputs<scalar_t>(c, bary_logits, offset_raw, rot_rel),
          kernels::AnchorOutputs<scalar_t>{means.data_ptr<scalar_t>(), ptr<scalar_t>(quats)},
          bary_logits.device());
    });
    ctx->save_for_backward({bary_logits, offset_raw, rot_rel});
    save_constants(ctx, c);
    return {means, quats};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const variable_list saved = ctx->get_saved_variables();
    const at::Tensor &bary_logits = saved[0], &offset_raw = saved[1], &rot_rel = saved[2];
    const c10::DeviceGuard on_device(bary_logits.device());
    const Constants c = saved_constants(ctx);
    const at::Tensor d_means =
        grads[0].defined() ? grads[0].contiguous() : at::zeros_like(bary_logits);
    const at::Tensor d_quats =
        c.lifted && grads[1].defined() ? grads[1].contiguous() : at::Tensor();
    at::Tensor g_bary = at::empty_like(bary_logits), g_offset, g_rot;
    if (c.lifted) {
      g_offset = at::empty_like(offset_raw);
      g_rot = at::empty_like(rot_rel);
    }
    AT_DISPATCH_FLOATING_TYPES(bary_logits.scalar_type(), "anchor_backward", [&] {
      run_backward(inputs<scalar_t>(c, bary_logits, offset_raw, rot_rel),
                   kernels::AnchorGradients<scalar_t>{
                       d_means.data_ptr<scalar_t>(), ptr<scalar_t>(d_quats),
                       g_bary.data_ptr<scalar_t>(), ptr<scalar_t>(g_offset), ptr<scalar_t>(g_rot)},
                   bary_logits.device());
    });
    return {g_bary, g_offset, g_rot, at::Tensor()};
  }
};

#ifdef DAMA_WITH_CUDA_KERNELS
constexpr bool kCudaKernels = true;
#else
constexpr bool kCudaKernels = false;
#endif

bool needs_no_grad(const at::Tensor& t) {
  return !t.defined() || !t.requires_grad();
}

}  // namespace

bool fusable(const AnchoredGaussians& g, const AnchorSurface& s) {
  if (g.mean_param == MeanParam::kFree) return false;
  for (const at::Tensor* t : {&g.face_id, &g.bary_logits, &g.offset_raw, &g.rot_rel, &s.vertices,
                              &s.faces, &s.vertex_normals, &s.face_quats}) {
    if (!t->defined()) return false;
  }
  if (g.mean_param == MeanParam::kPositive && !s.delta_min.defined()) return false;
  const at::Tensor& like = g.bary_logits;
  const at::ScalarType dtype = like.scalar_type();
  if (dtype != at::kFloat && dtype != at::kDouble) return false;
  if (!(like.device().is_cpu() || (like.device().is_cuda() && kCudaKernels))) return false;
  for (const at::Tensor* t : {&g.offset_raw, &g.rot_rel, &g.offset_base, &s.vertices,
                              &s.vertex_normals, &s.face_quats, &s.delta_min}) {
    if (t->defined() && (t->scalar_type() != dtype || t->device() != like.device())) return false;
  }
  for (const at::Tensor* t : {&g.face_id, &s.faces}) {
    if (t->scalar_type() != at::kLong || t->device() != like.device()) return false;
  }
  return needs_no_grad(g.offset_base) && needs_no_grad(s.vertices) &&
         needs_no_grad(s.vertex_normals) && needs_no_grad(s.face_quats) &&
         needs_no_grad(s.delta_min);
}

std::array<at::Tensor, 2> fused_anchor(const AnchoredGaussians& g, const AnchorSurface& s,
                                       bool lifted) {
  require(fusable(g, s), "fused_anchor", "these Gaussians and surface need the libtorch path");
  Constants c;
  c.face_id = g.face_id.contiguous();
  c.faces = s.faces.contiguous();
  c.vertices = s.vertices.contiguous();
  c.lifted = lifted;
  c.positive = g.mean_param == MeanParam::kPositive;
  // Empty where not lifted: an autograd function takes no undefined inputs.
  at::Tensor offset_raw = at::empty({0}, g.bary_logits.options()), rot_rel = offset_raw;
  if (lifted) {
    c.vertex_normals = s.vertex_normals.contiguous();
    c.face_quats = s.face_quats.contiguous();
    if (c.positive) c.delta_min = s.delta_min.contiguous();
    if (g.offset_base.defined()) c.offset_base = g.offset_base.contiguous();
    offset_raw = g.offset_raw.contiguous();
    rot_rel = g.rot_rel.contiguous();
  }
  const variable_list out =
      AnchorFunction::apply(g.bary_logits.contiguous(), offset_raw, rot_rel, c);
  return {out[0], lifted ? out[1] : at::Tensor()};
}

}  // namespace dama::model

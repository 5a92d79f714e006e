// The autograd boundary: validates inputs, owns every buffer as a tensor and calls the plain-C++
// kernels of the tensors' device (the CPU kernels; the CUDA ones for CUDA tensors, in a build with
// them). The background and the expected-depth division are ordinary libtorch ops on top of the
// one custom autograd function.
#include "dama/render/rasterize.h"

#include <c10/core/DeviceGuard.h>
#include <torch/torch.h>

#include <array>
#include <climits>
#include <cmath>
#include <cstring>
#include <vector>

#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/small_vectors.h"
#include "dama/render/backends.h"
#include "dama/render/cpu/raster_cpu.h"
#ifdef DAMA_WITH_CUDA_KERNELS
#include "dama/render/cuda/raster_cuda.h"
#endif

namespace dama::render {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

cpu::CameraParams camera_params(const geometry::Camera& camera, const RasterSettings& settings) {
  cpu::CameraParams p{};
  const auto& m = camera.world_to_camera;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) p.R[3 * r + c] = m[4 * r + c];
    p.t[r] = m[4 * r + 3];
  }
  for (int k = 0; k < 9; ++k) p.K[k] = camera.K[k];
  p.width = camera.width;
  p.height = camera.height;
  p.near_plane = settings.near_plane;
  p.far_plane = settings.far_plane;
  p.antialias_variance = settings.antialiased ? settings.antialias_variance : 0.0;
  return p;
}

// (N) contiguous; the kernels scale them by the anti-aliasing factor (camera_params()).
at::Tensor flat_opacities(const Splats& splats) {
  return splats.opacities.reshape({splats.means.size(0)}).contiguous();
}

at::Tensor pod_to_tensor(const void* data, size_t bytes) {
  at::Tensor t = at::empty({static_cast<int64_t>(bytes)}, at::kByte);
  std::memcpy(t.data_ptr<uint8_t>(), data, bytes);
  return t;
}

template <typename S>
cpu::SplatInputs<S> splat_inputs(const at::Tensor& means, const at::Tensor& quats,
                                 const at::Tensor& scales, const at::Tensor& opacities,
                                 const at::Tensor& features) {
  cpu::SplatInputs<S> in;
  in.means = means.data_ptr<S>();
  in.quats = quats.data_ptr<S>();
  in.scales = scales.data_ptr<S>();
  in.opacities = opacities.data_ptr<S>();
  in.features = features.data_ptr<S>();
  in.count = means.size(0);
  in.channels = static_cast<int>(features.size(1));
  return in;
}

// Everything the forward pass produces; the tensors after `median` are kept for the backward.
struct ForwardState {
  at::Tensor features, alpha, depth_sum, normals, median;
  at::Tensor projected, order, entry_base, tile_offset, tile_splats, tile_entry, final_T, last;
  int64_t visible_count = 0;
  int64_t evaluations = -1;  // counted only when asked for
};

template <typename S>
ForwardState run_forward(const at::Tensor& means, const at::Tensor& quats, const at::Tensor& scales,
                         const at::Tensor& opacities, const at::Tensor& features,
                         const cpu::CameraParams& cam, int64_t tile_size, bool count_evaluations) {
  const cpu::SplatInputs<S> in = splat_inputs<S>(means, quats, scales, opacities, features);
  const int64_t n = in.count;
  const int64_t C = in.channels;
  const int64_t H = cam.height, W = cam.width;
  const cpu::TileGrid grid =
      cpu::make_tile_grid(cam.width, cam.height, static_cast<int>(tile_size));
  ForwardState st;

  st.projected = at::empty(
      {std::max<int64_t>(1, n) * static_cast<int64_t>(sizeof(cpu::ProjectedSplat<S>))}, at::kByte);
  auto* proj = reinterpret_cast<cpu::ProjectedSplat<S>*>(st.projected.data_ptr<uint8_t>());
  const at::Tensor visible = at::empty({n}, at::kByte);
  cpu::project(in, cam, proj, visible.data_ptr<uint8_t>());

  st.order = at::empty({n}, at::kInt);
  st.entry_base = at::empty({n + 1}, at::kInt);
  int64_t entries = 0;
  st.visible_count =
      cpu::sort_and_count(proj, visible.data_ptr<uint8_t>(), n, grid, st.order.data_ptr<int32_t>(),
                          st.entry_base.data_ptr<int32_t>(), &entries);
  require(entries <= INT_MAX, "splats", "too many (tile, splat) pairs for one image");
  st.tile_offset = at::empty({grid.count() + 1}, at::kInt);
  st.tile_splats = at::empty({entries}, at::kInt);
  st.tile_entry = at::empty({entries}, at::kInt);
  cpu::fill_tiles(proj, st.order.data_ptr<int32_t>(), st.entry_base.data_ptr<int32_t>(),
                  st.visible_count, grid, st.tile_offset.data_ptr<int32_t>(),
                  st.tile_splats.data_ptr<int32_t>(), st.tile_entry.data_ptr<int32_t>());

  const auto opts = means.options();
  st.features = at::empty({H, W, C}, opts);
  st.alpha = at::empty({H, W, 1}, opts);
  st.depth_sum = at::empty({H, W, 1}, opts);
  st.normals = at::empty({H, W, 3}, opts);
  st.median = at::empty({H, W, 1}, opts);
  st.final_T = at::empty({H, W}, opts);
  st.last = at::empty({H, W}, at::kInt);
  at::Tensor tile_evaluations;
  cpu::ForwardOutputs<S> out{st.features.data_ptr<S>(),  st.alpha.data_ptr<S>(),
                             st.depth_sum.data_ptr<S>(), st.normals.data_ptr<S>(),
                             st.median.data_ptr<S>(),    st.final_T.data_ptr<S>(),
                             st.last.data_ptr<int32_t>()};
  if (count_evaluations) {
    tile_evaluations = at::zeros({grid.count()}, at::kLong);
    out.tile_evaluations = tile_evaluations.data_ptr<int64_t>();
  }
  cpu::forward(proj, in.features, in.channels, grid, st.tile_offset.data_ptr<int32_t>(),
               st.tile_splats.data_ptr<int32_t>(), out);
  if (count_evaluations) st.evaluations = tile_evaluations.sum().item<int64_t>();
  return st;
}

template <typename S>
variable_list forward_impl(AutogradContext* ctx, const at::Tensor& means, const at::Tensor& quats,
                           const at::Tensor& scales, const at::Tensor& opacities,
                           const at::Tensor& features, const cpu::CameraParams& cam,
                           int64_t tile_size) {
  ForwardState st =
      run_forward<S>(means, quats, scales, opacities, features, cam, tile_size, false);
  ctx->save_for_backward({means, quats, scales, opacities, features});
  auto& sd = ctx->saved_data;
  sd["projected"] = st.projected;
  sd["order"] = st.order;
  sd["entry_base"] = st.entry_base;
  sd["tile_offset"] = st.tile_offset;
  sd["tile_splats"] = st.tile_splats;
  sd["tile_entry"] = st.tile_entry;
  sd["final_T"] = st.final_T;
  sd["last"] = st.last;
  sd["camera"] = pod_to_tensor(&cam, sizeof cam);
  sd["tile_size"] = tile_size;
  sd["visible_count"] = st.visible_count;
  ctx->mark_non_differentiable({st.median});
  return {st.features, st.alpha, st.depth_sum, st.normals, st.median};
}

// A backward pass's saved inputs, camera and output cotangents (contiguous, in the inputs' dtype
// and device; zeros where undefined), as both devices' backward passes read them.
template <typename S>
struct BackwardInputs {
  variable_list saved;  // means, quats, scales, opacities, features
  cpu::SplatInputs<S> in;
  cpu::CameraParams cam;
  // features (H,W,C), alpha (H,W,1), depth sum (H,W,1), normals (H,W,3)
  std::array<at::Tensor, 4> cotangents;
  cpu::PixelCotangents<S> cot;
};

template <typename S>
BackwardInputs<S> backward_inputs(AutogradContext* ctx, const variable_list& grads) {
  BackwardInputs<S> b;
  b.saved = ctx->get_saved_variables();
  b.in = splat_inputs<S>(b.saved[0], b.saved[1], b.saved[2], b.saved[3], b.saved[4]);
  std::memcpy(&b.cam, ctx->saved_data["camera"].toTensor().data_ptr<uint8_t>(), sizeof b.cam);
  const int64_t H = b.cam.height, W = b.cam.width, C = b.in.channels;
  const std::array<std::vector<int64_t>, 4> shapes = {{{H, W, C}, {H, W, 1}, {H, W, 1}, {H, W, 3}}};
  const at::Tensor& like = b.saved[0];
  for (int i = 0; i < 4; ++i) {
    b.cotangents[i] = grads[i].defined() ? grads[i].to(like.scalar_type()).contiguous()
                                         : at::zeros(shapes[i], like.options());
  }
  b.cot = {b.cotangents[0].template data_ptr<S>(), b.cotangents[1].template data_ptr<S>(),
           b.cotangents[2].template data_ptr<S>(), b.cotangents[3].template data_ptr<S>()};
  return b;
}

// Zero-filled gradients of the five inputs, and the kernels' view of them.
template <typename S>
struct InputGradients {
  variable_list tensors;
  cpu::SplatGradients<S> out;
  variable_list returned() const {  // one per forward argument: the camera and tile size have none
    return {tensors[0], tensors[1], tensors[2], tensors[3], tensors[4], at::Tensor(), at::Tensor()};
  }
};

template <typename S>
InputGradients<S> zero_gradients(const variable_list& saved) {
  InputGradients<S> g;
  for (int i = 0; i < 5; ++i) g.tensors.push_back(at::zeros_like(saved[i]));
  g.out = {g.tensors[0].template data_ptr<S>(), g.tensors[1].template data_ptr<S>(),
           g.tensors[2].template data_ptr<S>(), g.tensors[3].template data_ptr<S>(),
           g.tensors[4].template data_ptr<S>()};
  return g;
}

template <typename S>
variable_list backward_impl(AutogradContext* ctx, const variable_list& grads) {
  const BackwardInputs<S> b = backward_inputs<S>(ctx, grads);
  auto& sd = ctx->saved_data;
  const cpu::TileGrid grid =
      cpu::make_tile_grid(b.cam.width, b.cam.height, static_cast<int>(sd["tile_size"].toInt()));
  const at::Tensor projected = sd["projected"].toTensor();
  const at::Tensor order = sd["order"].toTensor();
  const at::Tensor entry_base = sd["entry_base"].toTensor();
  const at::Tensor tile_offset = sd["tile_offset"].toTensor();
  const at::Tensor tile_splats = sd["tile_splats"].toTensor();
  const at::Tensor tile_entry = sd["tile_entry"].toTensor();
  const at::Tensor final_T = sd["final_T"].toTensor();
  const at::Tensor last = sd["last"].toTensor();
  const int64_t visible_count = sd["visible_count"].toInt();
  const auto* proj = reinterpret_cast<const cpu::ProjectedSplat<S>*>(projected.data_ptr<uint8_t>());

  at::Tensor slots =
      at::empty({tile_splats.numel() * cpu::Slot::size(b.in.channels)}, b.saved[0].options());
  cpu::backward_tiles(proj, b.in.features, b.in.channels, grid, tile_offset.data_ptr<int32_t>(),
                      tile_splats.data_ptr<int32_t>(), tile_entry.data_ptr<int32_t>(),
                      final_T.data_ptr<S>(), last.data_ptr<int32_t>(), b.cot, slots.data_ptr<S>());
  const InputGradients<S> g = zero_gradients<S>(b.saved);
  cpu::backward_splats(b.in, b.cam, proj, order.data_ptr<int32_t>(), entry_base.data_ptr<int32_t>(),
                       visible_count, slots.data_ptr<S>(), g.out);
  return g.returned();
}

#ifdef DAMA_WITH_CUDA_KERNELS
// The CUDA kernels' forward state (device buffers) rides in the autograd context as a byte tensor
// that owns it: freed with the graph, whether or not the backward runs.
at::Tensor hold_cuda_state(cuda::ForwardStatePtr state) {
  return at::from_blob(
      state.release(), {1},
      [](void* p) { cuda::ForwardStateDeleter()(static_cast<cuda::ForwardState*>(p)); },
      at::TensorOptions().dtype(at::kByte));
}

template <typename S>
variable_list forward_cuda(AutogradContext* ctx, const at::Tensor& means, const at::Tensor& quats,
                           const at::Tensor& scales, const at::Tensor& opacities,
                           const at::Tensor& features, const cpu::CameraParams& cam) {
  // The kernels and their buffers go to the current device: make it the splats' (cuda:N).
  const c10::DeviceGuard on_splats_device(means.device());
  const cpu::SplatInputs<S> in = splat_inputs<S>(means, quats, scales, opacities, features);
  const int64_t H = cam.height, W = cam.width, C = in.channels;
  const auto opts = means.options();
  const at::Tensor out_features = at::empty({H, W, C}, opts), alpha = at::empty({H, W, 1}, opts),
                   depth_sum = at::empty({H, W, 1}, opts), normals = at::empty({H, W, 3}, opts),
                   median = at::empty({H, W, 1}, opts), final_T = at::empty({H, W}, opts),
                   last = at::empty({H, W}, opts.dtype(at::kInt));
  const cpu::ForwardOutputs<S> out{out_features.data_ptr<S>(), alpha.data_ptr<S>(),
                                   depth_sum.data_ptr<S>(),    normals.data_ptr<S>(),
                                   median.data_ptr<S>(),       final_T.data_ptr<S>(),
                                   last.data_ptr<int32_t>()};
  ctx->save_for_backward({means, quats, scales, opacities, features});
  auto& sd = ctx->saved_data;
  sd["cuda_state"] = hold_cuda_state(cuda::forward<S>(in, cam, out));
  sd["final_T"] = final_T;
  sd["last"] = last;
  sd["camera"] = pod_to_tensor(&cam, sizeof cam);
  ctx->mark_non_differentiable({median});
  return {out_features, alpha, depth_sum, normals, median};
}

template <typename S>
variable_list backward_cuda(AutogradContext* ctx, const variable_list& grads) {
  const BackwardInputs<S> b = backward_inputs<S>(ctx, grads);
  const c10::DeviceGuard on_splats_device(b.saved[0].device());
  auto& sd = ctx->saved_data;
  const auto* state =
      reinterpret_cast<const cuda::ForwardState*>(sd["cuda_state"].toTensor().data_ptr<uint8_t>());
  const at::Tensor final_T = sd["final_T"].toTensor(), last = sd["last"].toTensor();
  const InputGradients<S> g = zero_gradients<S>(b.saved);
  cuda::backward<S>(*state, b.in, b.cam, final_T.data_ptr<S>(), last.data_ptr<int32_t>(), b.cot,
                    g.out);
  return g.returned();
}
#endif

class RasterizeFunction : public torch::autograd::Function<RasterizeFunction> {
 public:
  // Outputs: features (H,W,C) Σ w c, alpha (H,W,1), depth sum (H,W,1) Σ w z, normals (H,W,3),
  // median depth (H,W,1, non-differentiable).
  static variable_list forward(AutogradContext* ctx, at::Tensor means, at::Tensor quats,
                               at::Tensor scales, at::Tensor opacities, at::Tensor features,
                               const cpu::CameraParams& cam, int64_t tile_size) {
#ifdef DAMA_WITH_CUDA_KERNELS
    if (means.is_cuda()) {  // the kernels' own 16-pixel tiles: the image does not depend on it
      if (means.scalar_type() == at::kDouble)
        return forward_cuda<double>(ctx, means, quats, scales, opacities, features, cam);
      return forward_cuda<float>(ctx, means, quats, scales, opacities, features, cam);
    }
#endif
    if (means.scalar_type() == at::kDouble) {
      return forward_impl<double>(ctx, means, quats, scales, opacities, features, cam, tile_size);
    }
    return forward_impl<float>(ctx, means, quats, scales, opacities, features, cam, tile_size);
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const at::ScalarType dtype = ctx->get_saved_variables()[0].scalar_type();
#ifdef DAMA_WITH_CUDA_KERNELS
    if (ctx->saved_data.count("cuda_state")) {
      if (dtype == at::kDouble) return backward_cuda<double>(ctx, grads);
      return backward_cuda<float>(ctx, grads);
    }
#endif
    if (dtype == at::kDouble) {
      return backward_impl<double>(ctx, grads);
    }
    return backward_impl<float>(ctx, grads);
  }
};

void check_tensor(const at::Tensor& t, const std::string& field, int64_t rows, int64_t cols,
                  at::ScalarType dtype, at::Device device) {
  require(t.defined(), field, "is undefined");
  require(t.device() == device, field,
          "must be on the device of splats.means (" + device.str() + "), not " + t.device().str());
  require(t.scalar_type() == dtype, field,
          std::string("must have the dtype of splats.means (") + c10::toString(dtype) + ")");
  const bool ok = cols < 0 ? (t.dim() == 1 && t.size(0) == rows) ||
                                 (t.dim() == 2 && t.size(0) == rows && t.size(1) == 1)
                           : t.dim() == 2 && t.size(0) == rows && (cols == 0 || t.size(1) == cols);
  if (!ok) {
    std::string want = cols < 0
                           ? "(N) or (N,1)"
                           : "(N," + (cols == 0 ? std::string("C") : std::to_string(cols)) + ")";
    require(false, field,
            "has shape " + c10::str(t.sizes()) + ", expected " + want +
                " with N = " + std::to_string(rows));
  }
}

}  // namespace

bool cuda_kernels_built() {
#ifdef DAMA_WITH_CUDA_KERNELS
  return true;
#else
  return false;
#endif
}

at::Device select_device(const std::string& name, const std::string& source) {
  const bool usable = cuda_kernels_built() && torch::cuda::is_available();
  if (name == "auto") return usable ? at::Device(at::kCUDA, 0) : at::Device(at::kCPU);
  if (name == "cpu") return at::kCPU;
  int index = -1;
  if (name == "cuda") {
    index = 0;
  } else if (name.rfind("cuda:", 0) == 0 && name.size() > 5 && name.size() <= 8 &&
             name.find_first_not_of("0123456789", 5) == std::string::npos) {
    index = std::stoi(name.substr(5));
  }
  require(index >= 0, source, "'" + name + "' is not a device: cpu, cuda, cuda:N or auto");
  require(cuda_kernels_built(), source,
          name +
              ": this build has no CUDA kernels (configured without nvcc, or with "
              "-DDAMA_CUDA=OFF; docs/rasterizer.md)");
  require(torch::cuda::is_available(), source,
          name +
              ": libtorch sees no CUDA device (a CPU-only libtorch such as Debian's, or no GPU "
              "and driver here)");
  const auto count = static_cast<int>(torch::cuda::device_count());
  require(
      index < count, source,
      name + ": libtorch sees " + std::to_string(count) + " CUDA device" + (count == 1 ? "" : "s"));
  return {at::kCUDA, static_cast<at::DeviceIndex>(index)};
}

int64_t validate_splats(const Splats& s, const RasterSettings& settings) {
  require(s.means.defined(), "splats.means", "is undefined");
  require(s.means.dim() == 2 && s.means.size(1) == 3, "splats.means",
          "has shape " + c10::str(s.means.sizes()) + ", expected (N,3)");
  const at::ScalarType dtype = s.means.scalar_type();
  require(dtype == at::kFloat || dtype == at::kDouble, "splats.means",
          "must be float32 or float64");
  const int64_t n = s.means.size(0);
  require(n < INT_MAX, "splats.means", "too many splats");
  const at::Device device = s.means.device();
  require(device.is_cpu() || (device.is_cuda() && cuda_kernels_built()), "splats.means",
          "is on " + device.str() + "; this build renders on the CPU" +
              (cuda_kernels_built() ? " and CUDA devices" : " only (built without nvcc)"));
  check_tensor(s.means, "splats.means", n, 3, dtype, device);
  check_tensor(s.quats, "splats.quats", n, 4, dtype, device);
  check_tensor(s.scales, "splats.scales", n, 2, dtype, device);
  check_tensor(s.opacities, "splats.opacities", n, -1, dtype, device);
  check_tensor(s.features, "splats.features", n, 0, dtype, device);
  const int64_t C = s.features.size(1);
  require(C >= 1, "splats.features", "needs at least one channel");
#ifdef DAMA_WITH_CUDA_KERNELS
  require(!device.is_cuda() || C <= cuda::kMaxChannels, "splats.features",
          "has " + std::to_string(C) + " channels; the CUDA kernels take at most " +
              std::to_string(cuda::kMaxChannels));
#endif
  if (settings.background.defined()) {
    require(settings.background.dim() == 1 && settings.background.size(0) == C,
            "settings.background",
            "has shape " + c10::str(settings.background.sizes()) + ", expected (" +
                std::to_string(C) + ")");
  }
  require(settings.near_plane > 0 && settings.far_plane > settings.near_plane,
          "settings.near_plane", "needs 0 < near_plane < far_plane");
  require(settings.tile_size >= 1 && settings.tile_size <= 64, "settings.tile_size",
          "must be in [1, 64]");
  require(std::isfinite(settings.antialias_variance) && settings.antialias_variance > 0,
          "settings.antialias_variance", "must be a finite number > 0");
  return C;
}

at::Tensor antialiasing_factor(const at::Tensor& means, const at::Tensor& quats,
                               const at::Tensor& scales, const geometry::Camera& camera,
                               double near_plane, double variance) {
  const auto dtype = means.scalar_type();
  // The double matrix (world_to_camera_tensor() is float32), on the splats' device.
  const auto w2c = at::tensor(at::ArrayRef<double>(camera.world_to_camera.data(), 16), at::kDouble)
                       .view({4, 4})
                       .to(means.device(), dtype);
  const auto R = w2c.slice(0, 0, 3).slice(1, 0, 3);
  const auto p = means.matmul(R.t()) + w2c.slice(0, 0, 3).select(1, 3);  // (N,3) camera frame
  // Tangent axes s_u t_u, s_v t_v in the camera frame: (N,3,2).
  const auto axes = R.matmul(geometry::quat_to_matrix(quats).slice(2, 0, 2)) * scales.unsqueeze(1);
  const auto z = p.select(1, 2).clamp_min(near_plane).view({-1, 1});
  // d(pixel)/d(camera point) = K₂ₓ₂ [[1/z, 0, −x/z²], [0, 1/z, −y/z²]], applied to the axes.
  const auto dx = (axes.select(1, 0) - p.select(1, 0).view({-1, 1}) / z * axes.select(1, 2)) / z;
  const auto dy = (axes.select(1, 1) - p.select(1, 1).view({-1, 1}) / z * axes.select(1, 2)) / z;
  const auto row0 = camera.fx() * dx + camera.K[1] * dy;  // (N,2)
  const auto row1 = camera.fy() * dy;
  const auto det = row0.select(1, 0) * row1.select(1, 1) - row0.select(1, 1) * row1.select(1, 0);
  const auto a = geometry::squared_lengths(row0) + variance,
             b = row0.select(1, 0) * row1.select(1, 0) + row0.select(1, 1) * row1.select(1, 1),
             c = geometry::squared_lengths(row1) + variance;
  return det.abs() / (a * c - b * b).sqrt();
}

RasterStats raster_stats(const Splats& splats, const geometry::Camera& camera,
                         const RasterSettings& settings) {
  validate_splats(splats, settings);
  require(splats.means.device().is_cpu(), "splats.means", "raster_stats counts on the CPU only");
  geometry::validate_camera(camera, camera.name.empty() ? "camera" : "camera " + camera.name);
  const cpu::CameraParams cam = camera_params(camera, settings);
  at::NoGradGuard no_grad;
  const at::Tensor means = splats.means.contiguous(), quats = splats.quats.contiguous(),
                   scales = splats.scales.contiguous(), opacities = flat_opacities(splats),
                   features = splats.features.contiguous();
  const ForwardState st = means.scalar_type() == at::kDouble
                              ? run_forward<double>(means, quats, scales, opacities, features, cam,
                                                    settings.tile_size, true)
                              : run_forward<float>(means, quats, scales, opacities, features, cam,
                                                   settings.tile_size, true);
  RasterStats stats;
  stats.visible_splats = st.visible_count;
  stats.tile_entries = st.tile_splats.numel();
  stats.evaluations = st.evaluations;
  return stats;
}

RenderResult rasterize(const Splats& splats, const geometry::Camera& camera,
                       const RasterSettings& settings) {
  const int64_t C = validate_splats(splats, settings);
  geometry::validate_camera(camera, camera.name.empty() ? "camera" : "camera " + camera.name);
  const cpu::CameraParams cam = camera_params(camera, settings);
  const variable_list out = RasterizeFunction::apply(
      splats.means.contiguous(), splats.quats.contiguous(), splats.scales.contiguous(),
      flat_opacities(splats), splats.features.contiguous(), cam,
      static_cast<int64_t>(settings.tile_size));

  RenderResult r;
  r.alpha = out[1];
  r.features = out[0];
  if (settings.background.defined()) {
    const at::Tensor bg =
        settings.background.to(splats.means.device(), splats.means.scalar_type()).view({1, 1, C});
    r.features = r.features + (1 - r.alpha) * bg;
  }
  r.depth = out[2] / at::where(r.alpha > 0, r.alpha, at::ones_like(r.alpha));
  r.normals = out[3];
  r.median_depth = out[4];
  return r;
}

}  // namespace dama::render

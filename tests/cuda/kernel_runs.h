#pragma once
// One forward + backward of a scene through the CPU kernels and through the CUDA kernels, on host
// arrays (the CUDA run copies to the device and back). Shared by test_cuda_kernels and
// bench_cuda_rasterizer.
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "cuda/scenes.h"
#include "dama/render/cpu/raster_cpu.h"
#include "dama/render/cuda/raster_cuda.h"

namespace dama::cuda_checks {

namespace cpu = render::cpu;

struct Cotangents {
  std::vector<float> features, alpha, depth, normals;  // (H,W,C) (H,W) (H,W) (H,W,3)
};

inline Cotangents random_cotangents(const CameraParams& cam, int channels, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0, 1);
  const size_t P = static_cast<size_t>(cam.width) * cam.height;
  Cotangents c;
  for (auto* v : {&c.features, &c.alpha, &c.depth, &c.normals}) {
    const size_t n = v == &c.features ? P * channels : v == &c.normals ? P * 3 : P;
    v->resize(n);
    for (float& x : *v) x = normal(rng);
  }
  return c;
}

struct Run {
  std::vector<float> features, alpha, depth, normals, median, final_T;
  std::vector<int32_t> last;
  std::vector<float> d_means, d_quats, d_scales, d_opacities, d_features;
  int64_t visible = 0, entries = 0;
};

inline void size_outputs(Run& r, const Scene& s, const CameraParams& cam) {
  const size_t P = static_cast<size_t>(cam.width) * cam.height;
  r.features.resize(P * s.channels);
  r.alpha.resize(P);
  r.depth.resize(P);
  r.normals.resize(P * 3);
  r.median.resize(P);
  r.final_T.resize(P);
  r.last.resize(P);
  const size_t n = static_cast<size_t>(s.count());
  r.d_means.assign(n * 3, 0.f);
  r.d_quats.assign(n * 4, 0.f);
  r.d_scales.assign(n * 2, 0.f);
  r.d_opacities.assign(n, 0.f);
  r.d_features.assign(n * s.channels, 0.f);
}

inline cpu::SplatInputs<float> inputs_of(const Scene& s) {
  return {s.means.data(),    s.quats.data(), s.scales.data(), s.opacities.data(),
          s.features.data(), s.count(),      s.channels};
}

template <typename S>
std::vector<S> converted(const std::vector<float>& v) {
  return std::vector<S>(v.begin(), v.end());
}
template <typename S>
std::vector<float> as_float(const std::vector<S>& v) {
  return std::vector<float>(v.begin(), v.end());
}

// One forward + backward through the CPU kernels in S (float, or double for the kernels'
// float64 instantiations), the results given back in float.
template <typename S = float>
Run run_cpu(const Scene& s, const CameraParams& cam, const Cotangents& cot) {
  const size_t P = static_cast<size_t>(cam.width) * cam.height;
  const int64_t n = s.count();
  const std::vector<S> means = converted<S>(s.means), quats = converted<S>(s.quats),
                       scales = converted<S>(s.scales), opacities = converted<S>(s.opacities),
                       features = converted<S>(s.features);
  const std::vector<S> c_features = converted<S>(cot.features), c_alpha = converted<S>(cot.alpha),
                       c_depth = converted<S>(cot.depth), c_normals = converted<S>(cot.normals);
  std::vector<S> o_features(P * s.channels), alpha(P), depth(P), normals(P * 3), median(P),
      final_T(P);
  std::vector<S> d_means(n * 3), d_quats(n * 4), d_scales(n * 2), d_opacities(n),
      d_features(n * s.channels);
  Run r;
  r.last.resize(P);
  const cpu::SplatInputs<S> in{
      means.data(), quats.data(), scales.data(), opacities.data(), features.data(), n, s.channels};
  const cpu::TileGrid grid = cpu::make_tile_grid(cam.width, cam.height, 16);
  std::vector<cpu::ProjectedSplat<S>> projected(std::max<int64_t>(1, n));
  std::vector<uint8_t> visible(std::max<int64_t>(1, n));
  cpu::project(in, cam, projected.data(), visible.data());
  std::vector<int32_t> order(std::max<int64_t>(1, n)), entry_base(n + 1);
  r.visible = cpu::sort_and_count(projected.data(), visible.data(), n, grid, order.data(),
                                  entry_base.data(), &r.entries);
  std::vector<int32_t> tile_offset(grid.count() + 1), tile_splats(std::max<int64_t>(1, r.entries)),
      tile_entry(std::max<int64_t>(1, r.entries));
  cpu::fill_tiles(projected.data(), order.data(), entry_base.data(), r.visible, grid,
                  tile_offset.data(), tile_splats.data(), tile_entry.data());
  cpu::forward(projected.data(), in.features, in.channels, grid, tile_offset.data(),
               tile_splats.data(),
               cpu::ForwardOutputs<S>{o_features.data(), alpha.data(), depth.data(), normals.data(),
                                      median.data(), final_T.data(), r.last.data()});
  std::vector<S> slots(std::max<int64_t>(1, r.entries) * cpu::Slot::size(s.channels));
  cpu::backward_tiles(
      projected.data(), in.features, in.channels, grid, tile_offset.data(), tile_splats.data(),
      tile_entry.data(), final_T.data(), r.last.data(),
      cpu::PixelCotangents<S>{c_features.data(), c_alpha.data(), c_depth.data(), c_normals.data()},
      slots.data());
  cpu::backward_splats(in, cam, projected.data(), order.data(), entry_base.data(), r.visible,
                       slots.data(),
                       cpu::SplatGradients<S>{d_means.data(), d_quats.data(), d_scales.data(),
                                              d_opacities.data(), d_features.data()});
  r.features = as_float(o_features);
  r.alpha = as_float(alpha);
  r.depth = as_float(depth);
  r.normals = as_float(normals);
  r.median = as_float(median);
  r.final_T = as_float(final_T);
  r.d_means = as_float(d_means);
  r.d_quats = as_float(d_quats);
  r.d_scales = as_float(d_scales);
  r.d_opacities = as_float(d_opacities);
  r.d_features = as_float(d_features);
  return r;
}

// A host vector's copy on the device as T, freed with it.
template <typename T>
struct DeviceCopy {
  T* ptr = nullptr;
  size_t count = 0;
  template <typename U>
  explicit DeviceCopy(const std::vector<U>& host) : count(host.size()) {
    const std::vector<T> v(host.begin(), host.end());
    ptr = static_cast<T*>(render::cuda::device_alloc(count * sizeof(T)));
    render::cuda::copy_to_device(ptr, v.data(), count * sizeof(T));
  }
  // n values set to `fill` (NaN for outputs: an element the kernels never write cannot pass as 0).
  DeviceCopy(size_t n, T fill) : DeviceCopy(std::vector<T>(n, fill)) {}
  DeviceCopy(const DeviceCopy&) = delete;
  DeviceCopy& operator=(const DeviceCopy&) = delete;
  ~DeviceCopy() { render::cuda::device_free(ptr); }
  template <typename U>
  void to_host(std::vector<U>& host) const {
    std::vector<T> v(count);
    render::cuda::copy_to_host(v.data(), ptr, count * sizeof(T));
    host.assign(v.begin(), v.end());
  }
};

// Device copies of a scene, its cotangents and every output of one forward + backward, in S.
template <typename S = float>
struct DeviceRun {
  static constexpr S kUnset = std::numeric_limits<S>::quiet_NaN();
  DeviceCopy<S> means, quats, scales, opacities, features;
  DeviceCopy<S> c_features, c_alpha, c_depth, c_normals;
  DeviceCopy<S> o_features, o_alpha, o_depth, o_normals, o_median, o_final_T;
  DeviceCopy<int32_t> o_last;
  DeviceCopy<S> d_means, d_quats, d_scales, d_opacities, d_features;
  cpu::SplatInputs<S> in;
  DeviceRun(const Scene& s, const CameraParams& cam, const Cotangents& cot)
      : means(s.means),
        quats(s.quats),
        scales(s.scales),
        opacities(s.opacities),
        features(s.features),
        c_features(cot.features),
        c_alpha(cot.alpha),
        c_depth(cot.depth),
        c_normals(cot.normals),
        o_features(cot.features.size(), kUnset),
        o_alpha(cot.alpha.size(), kUnset),
        o_depth(cot.alpha.size(), kUnset),
        o_normals(cot.normals.size(), kUnset),
        o_median(cot.alpha.size(), kUnset),
        o_final_T(cot.alpha.size(), kUnset),
        o_last(cot.alpha.size(), -1),
        d_means(s.means.size(), kUnset),
        d_quats(s.quats.size(), kUnset),
        d_scales(s.scales.size(), kUnset),
        d_opacities(s.opacities.size(), kUnset),
        d_features(s.features.size(), kUnset) {
    in = {means.ptr, quats.ptr, scales.ptr, opacities.ptr, features.ptr, s.count(), s.channels};
  }
  render::cuda::ForwardStatePtr forward(const CameraParams& cam,
                                        render::cuda::ForwardStats* stats = nullptr) {
    return render::cuda::forward(
        in, cam,
        cpu::ForwardOutputs<S>{o_features.ptr, o_alpha.ptr, o_depth.ptr, o_normals.ptr,
                               o_median.ptr, o_final_T.ptr, o_last.ptr},
        stats);
  }
  void backward(const render::cuda::ForwardState& st, const CameraParams& cam) {
    render::cuda::backward(
        st, in, cam, o_final_T.ptr, o_last.ptr,
        cpu::PixelCotangents<S>{c_features.ptr, c_alpha.ptr, c_depth.ptr, c_normals.ptr},
        cpu::SplatGradients<S>{d_means.ptr, d_quats.ptr, d_scales.ptr, d_opacities.ptr,
                               d_features.ptr});
  }
};

// max |a − b| / max |b|: the error relative to the array's scale (the "relative" for
// arrays whose elements cross zero); infinite where a non-finite value differs.
inline double scale_error(const std::vector<float>& a, const std::vector<float>& b) {
  double diff = 0, scale = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    if (std::isfinite(a[i]) != std::isfinite(b[i])) return INFINITY;
    if (!std::isfinite(b[i])) continue;
    diff = std::max(diff, std::fabs(double(a[i]) - b[i]));
    scale = std::max(scale, std::fabs(double(b[i])));
  }
  return scale > 0 ? diff / scale : diff;
}

template <typename S = float>
Run run_cuda(const Scene& s, const CameraParams& cam, const Cotangents& cot) {
  DeviceRun<S> d(s, cam, cot);
  render::cuda::ForwardStats stats;
  const auto state = d.forward(cam, &stats);
  d.backward(*state, cam);
  Run r;
  r.visible = stats.visible_splats;
  r.entries = stats.tile_entries;
  d.o_features.to_host(r.features);
  d.o_alpha.to_host(r.alpha);
  d.o_depth.to_host(r.depth);
  d.o_normals.to_host(r.normals);
  d.o_median.to_host(r.median);
  d.o_final_T.to_host(r.final_T);
  d.o_last.to_host(r.last);
  d.d_means.to_host(r.d_means);
  d.d_quats.to_host(r.d_quats);
  d.d_scales.to_host(r.d_scales);
  d.d_opacities.to_host(r.d_opacities);
  d.d_features.to_host(r.d_features);
  return r;
}

}  // namespace dama::cuda_checks

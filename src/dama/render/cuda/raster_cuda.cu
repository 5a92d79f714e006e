// The CUDA kernels of the 2DGS surfel rasterizer (raster_cuda.h says what; the per-splat and
// per-pixel math are the CPU backend's own headers, compiled for the device).
#include "dama/render/cuda/raster_cuda.h"

#include <cuda_runtime.h>

#include <cub/cub.cuh>

#include <mutex>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "dama/render/cpu/pixel_math.h"
#include "dama/render/cpu/splat_math.h"
#include "dama/render/cuda/launch.h"

namespace dama::render::cuda {
namespace {

using cpu::CameraParams;
using cpu::ProjectedSplat;
using cpu::Slot;

constexpr int kBlock = kTileSize * kTileSize;

void check(cudaError_t e, const char* what, const char* file, int line) {
  if (e != cudaSuccess) {
    throw std::runtime_error(std::string("CUDA error in ") + what + " (" + file + ":" +
                             std::to_string(line) + "): " + cudaGetErrorString(e));
  }
}
#define DAMA_CUDA_CHECK(expr) check((expr), #expr, __FILE__, __LINE__)

cudaStream_t as_stream(void* s) {
  return static_cast<cudaStream_t>(s);
}

// Device buffer from the stream-ordered pool (cheap after the first frames), freed with its owner,
// on the device it came from: a forward state freed with its autograd graph may be freed while
// another device is the current one (cuda:N).
template <typename T>
struct Buffer {
  T* ptr = nullptr;
  cudaStream_t stream = nullptr;
  int device = 0;
  Buffer() = default;
  Buffer(size_t n, cudaStream_t s) : stream(s) {
    DAMA_CUDA_CHECK(cudaGetDevice(&device));
    if (n > 0) DAMA_CUDA_CHECK(cudaMallocAsync(reinterpret_cast<void**>(&ptr), n * sizeof(T), s));
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  Buffer(Buffer&& o) noexcept : ptr(o.ptr), stream(o.stream), device(o.device) { o.ptr = nullptr; }
  Buffer& operator=(Buffer&& o) noexcept {
    std::swap(ptr, o.ptr);
    std::swap(stream, o.stream);
    std::swap(device, o.device);
    return *this;
  }
  ~Buffer() {
    if (!ptr) return;
    int current = device;
    cudaGetDevice(&current);
    if (current != device) cudaSetDevice(device);
    cudaFreeAsync(ptr, stream);
    if (current != device) cudaSetDevice(current);
  }
};

__device__ __forceinline__ void tile_rect(const int32_t* rect, int* tx0, int* ty0, int* tx1,
                                          int* ty1) {
  *tx0 = rect[0] / kTileSize;
  *ty0 = rect[1] / kTileSize;
  *tx1 = rect[2] / kTileSize;
  *ty1 = rect[3] / kTileSize;
}

template <typename S>
__global__ void project_kernel(cpu::SplatInputs<S> in, CameraParams cam,
                               ProjectedSplat<S>* projected, int64_t* tiles_touched,
                               unsigned long long* visible_count) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= in.count) return;
  double mean[3], quat[4], scale[2];
  for (int k = 0; k < 3; ++k) mean[k] = in.means[3 * i + k];
  for (int k = 0; k < 4; ++k) quat[k] = in.quats[4 * i + k];
  for (int k = 0; k < 2; ++k) scale[k] = in.scales[2 * i + k];
  cpu::SplatGeometry g;
  ProjectedSplat<S> p;
  int64_t touched = 0;
  if (cpu::splat_geometry(mean, quat, scale, cam, &g) &&
      cpu::project_splat(g, cpu::drawn_opacity(g, in.opacities[i], cam), cam, &p)) {
    int tx0, ty0, tx1, ty1;
    tile_rect(p.rect, &tx0, &ty0, &tx1, &ty1);
    touched = int64_t{tx1 - tx0 + 1} * (ty1 - ty0 + 1);
    projected[i] = p;
    atomicAdd(visible_count, 1ull);
  }
  tiles_touched[i] = touched;
}

// One key per (tile, splat) pair, splat-major: (tile << 32) | depth bits (depth > 0, so the IEEE
// pattern orders like the value). A stable sort then orders each tile by depth, ties by index.
template <typename S>
__global__ void emit_keys_kernel(const ProjectedSplat<S>* projected, const int64_t* tiles_touched,
                                 const int64_t* inclusive_offsets, int64_t n, int tiles_x,
                                 unsigned long long* keys, int32_t* values) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= n || tiles_touched[i] == 0) return;
  int64_t e = inclusive_offsets[i] - tiles_touched[i];
  const ProjectedSplat<S>& p = projected[i];
  int tx0, ty0, tx1, ty1;
  tile_rect(p.rect, &tx0, &ty0, &tx1, &ty1);
  const unsigned long long depth = __float_as_uint(p.depth);
  for (int ty = ty0; ty <= ty1; ++ty) {
    for (int tx = tx0; tx <= tx1; ++tx) {
      keys[e] = (static_cast<unsigned long long>(ty * tiles_x + tx) << 32) | depth;
      values[e] = static_cast<int32_t>(i);
      ++e;
    }
  }
}

// ranges[2t], ranges[2t+1]: tile t's [begin, end) in the sorted lists (both 0 when empty).
__global__ void tile_ranges_kernel(const unsigned long long* keys, int64_t entries,
                                   int32_t* ranges) {
  const int64_t e = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (e >= entries) return;
  const int64_t tile = static_cast<int64_t>(keys[e] >> 32);
  if (e == 0 || static_cast<int64_t>(keys[e - 1] >> 32) != tile) ranges[2 * tile] = e;
  if (e == entries - 1 || static_cast<int64_t>(keys[e + 1] >> 32) != tile) {
    ranges[2 * tile + 1] = e + 1;
  }
}

// kFixed > 0: exactly that many channels (unrolled, in registers); 0: `channels` ≤ kMaxChannels
// (accumulators indexed at run time: the backward's go to local memory).
template <typename S, int kFixed>
__global__ void __launch_bounds__(kBlock)
    forward_kernel(const ProjectedSplat<S>* projected, const S* features, int channels,
                   const int32_t* ranges, const int32_t* tile_splats, int width, int height,
                   cpu::ForwardOutputs<S> out) {
  constexpr int kAcc = kFixed > 0 ? kFixed : kMaxChannels;
  const int C = kFixed > 0 ? kFixed : channels;
  const int64_t tile = blockIdx.y * static_cast<int64_t>(gridDim.x) + blockIdx.x;
  const int tid = threadIdx.y * kTileSize + threadIdx.x;
  const int col = blockIdx.x * kTileSize + threadIdx.x;
  const int row = blockIdx.y * kTileSize + threadIdx.y;
  const bool inside = col < width && row < height;

  cpu::PixelForward<S> px;
  px.done = !inside;  // pixels past the image edge never blend
  S acc[kAcc];
#pragma unroll
  for (int k = 0; k < kAcc; ++k) acc[k] = S(0);

  __shared__ ProjectedSplat<S> batch[kBlock];
  __shared__ int32_t batch_id[kBlock];
  const int32_t begin = ranges[2 * tile], end = ranges[2 * tile + 1];
  for (int32_t start = begin; start < end; start += kBlock) {
    if (__syncthreads_count(px.done) == kBlock) break;
    if (start + tid < end) {
      const int32_t id = tile_splats[start + tid];
      batch_id[tid] = id;
      batch[tid] = projected[id];
    }
    __syncthreads();
    const int n = min(kBlock, end - start);
    for (int j = 0; j < n && !px.done; ++j) {
      cpu::blend_splat(batch[j], features + static_cast<int64_t>(batch_id[j]) * C, C, col, row,
                       start + j - begin + 1, px, acc);
    }
  }
  if (!inside) return;
  const int64_t g = static_cast<int64_t>(row) * width + col;
#pragma unroll
  for (int k = 0; k < kAcc; ++k) {
    if (k < C) out.features[g * C + k] = acc[k];
  }
  for (int k = 0; k < 3; ++k) out.normals[g * 3 + k] = px.normal[k];
  out.alpha[g] = S(1) - px.T;
  out.final_T[g] = px.T;
  out.depth_sum[g] = px.depth;
  out.median[g] = px.median;
  out.last[g] = px.last;
}

template <typename S>
__device__ __forceinline__ S warp_sum(S v) {
#pragma unroll
  for (int offset = 16; offset > 0; offset /= 2) v += __shfl_down_sync(0xffffffffu, v, offset);
  return v;
}

template <typename S, int kFixed>
__global__ void __launch_bounds__(kBlock)
    backward_kernel(const ProjectedSplat<S>* projected, const S* features, int channels,
                    const int32_t* ranges, const int32_t* tile_splats, int width, int height,
                    const S* final_T, const int32_t* last, cpu::PixelCotangents<S> cot,
                    double* splat_slots) {
  constexpr int kAcc = kFixed > 0 ? kFixed : kMaxChannels;
  constexpr int kSlot = Slot::size(kAcc);
  const int C = kFixed > 0 ? kFixed : channels;
  const int G = Slot::size(C);
  const int64_t tile = blockIdx.y * static_cast<int64_t>(gridDim.x) + blockIdx.x;
  const int tid = threadIdx.y * kTileSize + threadIdx.x;
  const int lane = tid % 32;
  const int col = blockIdx.x * kTileSize + threadIdx.x;
  const int row = blockIdx.y * kTileSize + threadIdx.y;
  const bool inside = col < width && row < height;
  const int64_t g = inside ? static_cast<int64_t>(row) * width + col : 0;

  cpu::PixelBackward<S> px;
  S g_features[kAcc];
#pragma unroll
  for (int k = 0; k < kAcc; ++k) g_features[k] = S(0);
  px.last = 0;  // pixels past the image edge have no contributor
  px.T = px.final_T = S(1);
  px.s_dot = px.g_alpha = px.g_depth = S(0);
  for (int m = 0; m < 3; ++m) px.g_normal[m] = S(0);
  if (inside) {
    px.T = px.final_T = final_T[g];
    px.last = last[g];
    px.g_alpha = cot.alpha[g];
    px.g_depth = cot.depth_sum[g];
    for (int m = 0; m < 3; ++m) px.g_normal[m] = cot.normals[3 * g + m];
#pragma unroll
    for (int k = 0; k < kAcc; ++k) {
      if (k < C) g_features[k] = cot.features[g * C + k];
    }
  }

  __shared__ ProjectedSplat<S> batch[kBlock];
  __shared__ int32_t batch_id[kBlock];
  __shared__ int max_last;
  if (tid == 0) max_last = 0;
  __syncthreads();
  atomicMax(&max_last, px.last);
  __syncthreads();
  const int32_t begin = ranges[2 * tile];
  // Splats behind every pixel's last contributor receive nothing.
  for (int32_t hi = begin + max_last; hi > begin; hi -= kBlock) {
    const int32_t lo = max(begin, hi - kBlock);
    __syncthreads();
    if (hi - 1 - tid >= lo) {
      const int32_t id = tile_splats[hi - 1 - tid];
      batch_id[tid] = id;
      batch[tid] = projected[id];
    }
    __syncthreads();
    for (int j = 0; j < hi - lo; ++j) {
      const ProjectedSplat<S>& s = batch[j];
      const int32_t id = batch_id[j];
      S slot[kSlot];
#pragma unroll
      for (int m = 0; m < kSlot; ++m) slot[m] = S(0);
      const bool contributed =
          inside && cpu::unblend_splat(s, features + static_cast<int64_t>(id) * C, C, col, row,
                                       hi - 1 - j - begin, px, g_features, slot);
      if (!__any_sync(0xffffffffu, contributed)) continue;
      double* dst = splat_slots + static_cast<int64_t>(id) * G;
#pragma unroll
      for (int m = 0; m < kSlot; ++m) {
        if (m >= G) break;
        const S v = warp_sum(slot[m]);
        if (lane == 0 && v != S(0)) atomicAdd(dst + m, static_cast<double>(v));
      }
    }
  }
}

template <typename S>
__global__ void splat_backward_kernel(cpu::SplatInputs<S> in, CameraParams cam,
                                      const ProjectedSplat<S>* projected,
                                      const int64_t* tiles_touched, const double* splat_slots,
                                      cpu::SplatGradients<S> grads) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= in.count) return;
  const int C = in.channels;
  const int G = Slot::size(C);
  if (tiles_touched[i] == 0) {  // culled
    for (int j = 0; j < 3; ++j) grads.means[3 * i + j] = S(0);
    for (int j = 0; j < 4; ++j) grads.quats[4 * i + j] = S(0);
    for (int j = 0; j < 2; ++j) grads.scales[2 * i + j] = S(0);
    grads.opacities[i] = S(0);
    for (int j = 0; j < C; ++j) grads.features[i * C + j] = S(0);
    return;
  }
  const double* sum = splat_slots + i * G;
  double mean[3], quat[4], scale[2];
  for (int j = 0; j < 3; ++j) mean[j] = in.means[3 * i + j];
  for (int j = 0; j < 4; ++j) quat[j] = in.quats[4 * i + j];
  for (int j = 0; j < 2; ++j) scale[j] = in.scales[2 * i + j];
  cpu::SplatGeometry geo;
  cpu::splat_geometry(mean, quat, scale, cam, &geo);  // visible, so it succeeds as in the forward
  const double centre[2] = {static_cast<double>(projected[i].centre[0]),
                            static_cast<double>(projected[i].centre[1])};
  cpu::SplatGrads out;
  cpu::splat_vjp(geo, scale, in.opacities[i], centre, sum, cam, &out);
  for (int j = 0; j < 3; ++j) grads.means[3 * i + j] = static_cast<S>(out.mean[j]);
  for (int j = 0; j < 4; ++j) grads.quats[4 * i + j] = static_cast<S>(out.quat[j]);
  for (int j = 0; j < 2; ++j) grads.scales[2 * i + j] = static_cast<S>(out.scale[j]);
  grads.opacities[i] = static_cast<S>(out.opacity);
  for (int j = 0; j < C; ++j) grads.features[i * C + j] = static_cast<S>(sum[Slot::kFeatures + j]);
}

// Once per device, before its first frame: the stream-ordered pool keeps what is freed (its
// default threshold 0 hands it back to the driver at every synchronisation, and every frame
// synchronises), so that the frames after the first allocate nothing new.
void keep_pool_memory() {
  static std::mutex mutex;
  static std::vector<bool> kept;  // per device index
  int device = 0;
  DAMA_CUDA_CHECK(cudaGetDevice(&device));
  const std::lock_guard<std::mutex> lock(mutex);
  if (device < static_cast<int>(kept.size()) && kept[device]) return;
  cudaMemPool_t pool;
  DAMA_CUDA_CHECK(cudaDeviceGetDefaultMemPool(&pool, device));
  uint64_t threshold = UINT64_MAX;
  DAMA_CUDA_CHECK(cudaMemPoolSetAttribute(pool, cudaMemPoolAttrReleaseThreshold, &threshold));
  if (device >= static_cast<int>(kept.size())) kept.resize(device + 1);
  kept[device] = true;
}

// Calls launch(std::integral_constant<int, kFixed>) with the kernels' channel count: the widths
// of dama's loops have kernels of their own (RGB 3; a stage-3 layer's RGB + ownership 4; stage 1's
// label logits 7; the joint step's RGB + labels 10), any other width the general kernel (0).
template <typename Launch>
void with_channel_kernel(int channels, Launch&& launch) {
  switch (channels) {
    case 3:
      return launch(std::integral_constant<int, 3>());
    case 4:
      return launch(std::integral_constant<int, 4>());
    case 7:
      return launch(std::integral_constant<int, 7>());
    case 10:
      return launch(std::integral_constant<int, 10>());
    default:
      return launch(std::integral_constant<int, 0>());
  }
}

int blocks_for(int64_t n, int threads) {
  return static_cast<int>((n + threads - 1) / threads);
}

int key_bits(int64_t tiles) {
  int bits = 1;
  while ((int64_t{1} << bits) < tiles) ++bits;
  return 32 + bits;
}

void check_channels(int channels) {
  if (channels < 1 || channels > kMaxChannels) {
    throw std::runtime_error("CUDA rasterizer: " + std::to_string(channels) +
                             " feature channels, supported 1.." + std::to_string(kMaxChannels));
  }
}

}  // namespace

struct ForwardState {
  int width = 0, height = 0;
  int64_t count = 0;
  int channels = 0;
  int tiles_x = 0, tiles_y = 0;
  Buffer<uint8_t> projected;      // count × ProjectedSplat<S>
  Buffer<int64_t> tiles_touched;  // count: 0 for culled splats
  Buffer<int32_t> ranges;         // 2 × tiles
  Buffer<int32_t> tile_splats;    // entries, sorted by (tile, depth, index)
};

void ForwardStateDeleter::operator()(ForwardState* s) const {
  delete s;
}

bool device_available(std::string* why) {
  int count = 0;
  const cudaError_t e = cudaGetDeviceCount(&count);
  if (e != cudaSuccess) {
    cudaGetLastError();  // clear the sticky error of a missing driver
    if (why) *why = cudaGetErrorString(e);
    return false;
  }
  if (count == 0) {
    if (why) *why = "no CUDA device";
    return false;
  }
  cudaFuncAttributes attributes;
  const cudaError_t image = cudaFuncGetAttributes(&attributes, project_kernel<float>);
  if (image != cudaSuccess) {  // e.g. a GPU older than the architectures built for
    cudaGetLastError();
    if (why) *why = device_name() + ": " + cudaGetErrorString(image);
    return false;
  }
  try {
    keep_pool_memory();
  } catch (const std::runtime_error& err) {
    if (why) *why = err.what();
    return false;
  }
  return true;
}

std::string device_name() {
  int device = 0;
  DAMA_CUDA_CHECK(cudaGetDevice(&device));
  cudaDeviceProp p{};
  DAMA_CUDA_CHECK(cudaGetDeviceProperties(&p, device));
  return std::string(p.name) + ", compute capability " + std::to_string(p.major) + "." +
         std::to_string(p.minor);
}

void* device_alloc(size_t bytes) {
  void* p = nullptr;
  if (bytes > 0) DAMA_CUDA_CHECK(cudaMalloc(&p, bytes));
  return p;
}
void device_free(void* p) {
  if (p) cudaFree(p);
}
void copy_to_device(void* dst, const void* src, size_t bytes) {
  if (bytes > 0) DAMA_CUDA_CHECK(cudaMemcpy(dst, src, bytes, cudaMemcpyHostToDevice));
}
void copy_to_host(void* dst, const void* src, size_t bytes) {
  if (bytes > 0) DAMA_CUDA_CHECK(cudaMemcpy(dst, src, bytes, cudaMemcpyDeviceToHost));
}
void synchronize() {
  DAMA_CUDA_CHECK(cudaDeviceSynchronize());
}

template <typename S>
ForwardStatePtr forward(const cpu::SplatInputs<S>& in, const cpu::CameraParams& cam,
                        const cpu::ForwardOutputs<S>& out, ForwardStats* stats, void* stream_) {
  check_channels(in.channels);
  if (cam.width < 1 || cam.height < 1) {
    throw std::runtime_error("CUDA rasterizer: the image has no pixels");
  }
  if (out.tile_evaluations) {
    throw std::runtime_error("CUDA rasterizer: tile evaluations are not counted on the GPU");
  }
  keep_pool_memory();
  const cudaStream_t stream = as_stream(stream_);
  ForwardStatePtr st(new ForwardState);
  const int64_t n = in.count;
  st->width = cam.width;
  st->height = cam.height;
  st->count = n;
  st->channels = in.channels;
  st->tiles_x = (cam.width + kTileSize - 1) / kTileSize;
  st->tiles_y = (cam.height + kTileSize - 1) / kTileSize;
  const int64_t tiles = static_cast<int64_t>(st->tiles_x) * st->tiles_y;
  st->projected = Buffer<uint8_t>(std::max<int64_t>(1, n) * sizeof(ProjectedSplat<S>), stream);
  st->tiles_touched = Buffer<int64_t>(std::max<int64_t>(1, n), stream);
  st->ranges = Buffer<int32_t>(2 * tiles, stream);
  auto* projected = reinterpret_cast<ProjectedSplat<S>*>(st->projected.ptr);
  DAMA_CUDA_CHECK(cudaMemsetAsync(st->ranges.ptr, 0, 2 * tiles * sizeof(int32_t), stream));

  Buffer<unsigned long long> visible(1, stream);
  DAMA_CUDA_CHECK(cudaMemsetAsync(visible.ptr, 0, sizeof(unsigned long long), stream));
  int64_t entries = 0;
  if (n > 0) {
    launch_kernel(project_kernel<S>, blocks_for(n, 256), 256, stream, in, cam, projected,
                  st->tiles_touched.ptr, visible.ptr);
    DAMA_CUDA_CHECK(cudaGetLastError());
    Buffer<int64_t> offsets(n, stream);
    size_t temp_bytes = 0;
    DAMA_CUDA_CHECK(cub::DeviceScan::InclusiveSum(nullptr, temp_bytes, st->tiles_touched.ptr,
                                                  offsets.ptr, n, stream));
    Buffer<uint8_t> temp(temp_bytes, stream);
    DAMA_CUDA_CHECK(cub::DeviceScan::InclusiveSum(temp.ptr, temp_bytes, st->tiles_touched.ptr,
                                                  offsets.ptr, n, stream));
    DAMA_CUDA_CHECK(cudaMemcpyAsync(&entries, offsets.ptr + (n - 1), sizeof entries,
                                    cudaMemcpyDeviceToHost, stream));
    DAMA_CUDA_CHECK(cudaStreamSynchronize(stream));
    if (entries > INT32_MAX) {
      throw std::runtime_error("CUDA rasterizer: too many (tile, splat) pairs for one image");
    }
    if (entries > 0) {
      Buffer<unsigned long long> keys(entries, stream), keys_sorted(entries, stream);
      Buffer<int32_t> values(entries, stream);
      st->tile_splats = Buffer<int32_t>(entries, stream);
      launch_kernel(emit_keys_kernel<S>, blocks_for(n, 256), 256, stream, projected,
                    st->tiles_touched.ptr, offsets.ptr, n, st->tiles_x, keys.ptr, values.ptr);
      DAMA_CUDA_CHECK(cudaGetLastError());
      const int end_bit = key_bits(tiles);
      size_t sort_bytes = 0;
      DAMA_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(
          nullptr, sort_bytes, keys.ptr, keys_sorted.ptr, values.ptr, st->tile_splats.ptr, entries,
          0, end_bit, stream));
      Buffer<uint8_t> sort_temp(sort_bytes, stream);
      DAMA_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(
          sort_temp.ptr, sort_bytes, keys.ptr, keys_sorted.ptr, values.ptr, st->tile_splats.ptr,
          entries, 0, end_bit, stream));
      launch_kernel(tile_ranges_kernel, blocks_for(entries, 256), 256, stream, keys_sorted.ptr,
                    entries, st->ranges.ptr);
      DAMA_CUDA_CHECK(cudaGetLastError());
    }
  }

  const dim3 grid(st->tiles_x, st->tiles_y), block(kTileSize, kTileSize);
  const S* features = in.features;
  const int32_t* splats = st->tile_splats.ptr;
  with_channel_kernel(in.channels, [&](auto fixed) {
    launch_kernel(forward_kernel<S, decltype(fixed)::value>, grid, block, stream, projected,
                  features, in.channels, st->ranges.ptr, splats, cam.width, cam.height, out);
  });
  DAMA_CUDA_CHECK(cudaGetLastError());
  unsigned long long visible_count = 0;
  if (stats) {
    DAMA_CUDA_CHECK(cudaMemcpyAsync(&visible_count, visible.ptr, sizeof visible_count,
                                    cudaMemcpyDeviceToHost, stream));
  }
  DAMA_CUDA_CHECK(cudaStreamSynchronize(stream));
  if (stats) {
    stats->visible_splats = static_cast<int64_t>(visible_count);
    stats->tile_entries = entries;
  }
  return st;
}

template <typename S>
void backward(const ForwardState& st, const cpu::SplatInputs<S>& in, const cpu::CameraParams& cam,
              const S* final_T, const int32_t* last, const cpu::PixelCotangents<S>& cot,
              const cpu::SplatGradients<S>& grads, void* stream_) {
  check_channels(in.channels);
  if (in.count != st.count || in.channels != st.channels || cam.width != st.width ||
      cam.height != st.height) {
    throw std::runtime_error("CUDA rasterizer: backward inputs differ from the forward's");
  }
  const cudaStream_t stream = as_stream(stream_);
  const int64_t n = in.count;
  if (n == 0) return;
  const int G = Slot::size(in.channels);
  Buffer<double> slots(n * G, stream);
  DAMA_CUDA_CHECK(cudaMemsetAsync(slots.ptr, 0, n * G * sizeof(double), stream));
  const auto* projected = reinterpret_cast<const ProjectedSplat<S>*>(st.projected.ptr);
  const dim3 grid(st.tiles_x, st.tiles_y), block(kTileSize, kTileSize);
  with_channel_kernel(in.channels, [&](auto fixed) {
    launch_kernel(backward_kernel<S, decltype(fixed)::value>, grid, block, stream, projected,
                  in.features, in.channels, st.ranges.ptr, st.tile_splats.ptr, cam.width,
                  cam.height, final_T, last, cot, slots.ptr);
  });
  DAMA_CUDA_CHECK(cudaGetLastError());
  launch_kernel(splat_backward_kernel<S>, blocks_for(n, 128), 128, stream, in, cam, projected,
                st.tiles_touched.ptr, slots.ptr, grads);
  DAMA_CUDA_CHECK(cudaGetLastError());
  DAMA_CUDA_CHECK(cudaStreamSynchronize(stream));
}

#define DAMA_INSTANTIATE(S)                                                                 \
  template ForwardStatePtr forward<S>(const cpu::SplatInputs<S>&, const cpu::CameraParams&, \
                                      const cpu::ForwardOutputs<S>&, ForwardStats*, void*); \
  template void backward<S>(const ForwardState&, const cpu::SplatInputs<S>&,                \
                            const cpu::CameraParams&, const S*, const int32_t*,             \
                            const cpu::PixelCotangents<S>&, const cpu::SplatGradients<S>&, void*);

DAMA_INSTANTIATE(float)
DAMA_INSTANTIATE(double)
#undef DAMA_INSTANTIATE

}  // namespace dama::render::cuda

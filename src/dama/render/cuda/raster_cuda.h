#pragma once
// CUDA backend of the 2DGS surfel rasterizer: the CPU backend's semantics (docs/rasterizer.md,
// render/cpu/raster_cpu.h) on device buffers. Plain C++ over raw device pointers: no libtorch
// here, no CUDA header for the caller (streams are passed as void*, 0 = the default stream).
//
// Pipeline: project (per splat, in double, render/cpu/splat_math.h) → tile binning (an inclusive
// scan of each splat's tile count, one (tile, depth) key per pair, CUB radix sort, per-tile ranges)
// → forward (one 16×16 block per tile, splats staged in shared memory in batches, per-pixel rule
// render/cpu/pixel_math.h). Backward: per tile, back to front over the same lists, each pixel's
// share of a splat's gradient slot summed over the warp and added atomically into a per-splat
// slot (double); then one thread per splat pushes its slot through the projection VJP. Splats in
// a tile are ordered by centre depth, ties by index, as on the CPU.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "dama/render/cpu/raster_cpu.h"

namespace dama::render::cuda {

constexpr int kTileSize = 16;     // pixels per tile side (the image does not depend on it)
constexpr int kMaxChannels = 32;  // feature channels per splat

// Whether a CUDA device can run the kernels; otherwise *why says why not (driver, no device).
bool device_available(std::string* why = nullptr);
// "NVIDIA H100 80GB HBM3, compute capability 9.0" of the current device.
std::string device_name();

// Device memory for callers without a tensor library (the kernel checks and benchmarks).
void* device_alloc(size_t bytes);
void device_free(void* p);
void copy_to_device(void* dst, const void* src, size_t bytes);
void copy_to_host(void* dst, const void* src, size_t bytes);
void synchronize();

// What the forward pass keeps for the backward: projected splats, per-tile lists (device memory,
// freed with it).
struct ForwardState;
struct ForwardStateDeleter {
  void operator()(ForwardState* s) const;
};
using ForwardStatePtr = std::unique_ptr<ForwardState, ForwardStateDeleter>;

struct ForwardStats {
  int64_t visible_splats = 0;  // splats that survived culling
  int64_t tile_entries = 0;    // (tile, splat) pairs after binning
};

// Forward pass. `in` and every pointer of `out` are device pointers (out.tile_evaluations must be
// null: not counted on the GPU); out.features (H,W,C), alpha, depth_sum, median, final_T (H,W),
// normals (H,W,3), last (H,W) int32. Throws std::runtime_error on a CUDA error or C outside
// [1, kMaxChannels]. Synchronises with the stream before returning (the entry count decides the
// sizes of the tile lists).
template <typename S>
ForwardStatePtr forward(const cpu::SplatInputs<S>& in, const cpu::CameraParams& cam,
                        const cpu::ForwardOutputs<S>& out, ForwardStats* stats = nullptr,
                        void* stream = nullptr);

// Backward pass of the forward that produced `state` (same inputs and camera). final_T and last
// are the forward's outputs; cot and grads are device pointers. Every gradient element is
// written (zero for culled splats).
template <typename S>
void backward(const ForwardState& state, const cpu::SplatInputs<S>& in,
              const cpu::CameraParams& cam, const S* final_T, const int32_t* last,
              const cpu::PixelCotangents<S>& cot, const cpu::SplatGradients<S>& grads,
              void* stream = nullptr);

}  // namespace dama::render::cuda

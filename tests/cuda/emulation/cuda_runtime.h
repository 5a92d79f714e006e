#pragma once
// A host emulation of the part of the CUDA runtime and device language that dama's kernels use,
// so that their own sources (src/dama/render/cuda/raster_cuda.cu, src/dama/model/cuda/
// anchor_cuda.cu) compile as C++ and run on the CPU in the kernel check, without nvcc or a GPU.
// This header stands in for <cuda_runtime.h> (its folder comes first on the include path).
//
// Each block runs to completion before the next; each of its threads is a fiber of its own
// (emulation.cpp), switched only at a barrier or a warp collective, in thread order: ascending,
// or descending with DAMA_CUDA_EMULATION_ORDER=descending (each order exposes the reads that lack
// a barrier in one direction). So the kernels run with CUDA's semantics for what they use:
// - __syncthreads, __syncthreads_count: every live thread of the block arrives first;
// - __any_sync, __shfl_down_sync (full-warp masks only): every lane of the warp arrives first;
// - a barrier some threads cannot reach (a divergent barrier) is reported as a launch error, as
//   are launch configurations CUDA refuses (empty grid, over 1024 threads a block);
// - __shared__ variables are one per kernel (blocks do not overlap);
// - device memory is host memory, registered: copies and frees outside it fail, and new
//   allocations hold 0xff bytes (NaN for floats), so that a kernel reading memory nobody wrote
//   gives itself away.
// Not emulated: concurrency between blocks, streams (every call completes before it returns),
// device arithmetic (the host's IEEE arithmetic and libm).
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <tuple>
#include <type_traits>
#include <utility>

#define DAMA_CUDA_EMULATION 1

// CUDA's own names, reserved identifiers to the host compiler.
// NOLINTBEGIN(bugprone-reserved-identifier)

#define __global__
#define __device__
#define __host__
#define __forceinline__ inline
#define __shared__ static
#define __launch_bounds__(...)

struct uint3 {
  unsigned x, y, z;
};
struct dim3 {
  unsigned x = 1, y = 1, z = 1;
  dim3(unsigned x_ = 1, unsigned y_ = 1, unsigned z_ = 1) : x(x_), y(y_), z(z_) {}
};

enum cudaError_t {
  cudaSuccess = 0,
  cudaErrorInvalidValue = 1,
  cudaErrorMemoryAllocation = 2,
  cudaErrorInvalidConfiguration = 9,
  cudaErrorLaunchFailure = 719,
};
enum cudaMemcpyKind {
  cudaMemcpyHostToHost = 0,
  cudaMemcpyHostToDevice = 1,
  cudaMemcpyDeviceToHost = 2,
  cudaMemcpyDeviceToDevice = 3,
};
enum cudaMemPoolAttr { cudaMemPoolAttrReleaseThreshold = 4 };
using cudaStream_t = struct CUstream_st*;
using cudaMemPool_t = struct CUmemPoolHandle_st*;

struct cudaDeviceProp {
  char name[256];
  int major, minor;
};
struct cudaFuncAttributes {
  int maxThreadsPerBlock;
};

// The runtime API (emulation.cpp). Errors are returned and kept for cudaGetLastError as CUDA's.
const char* cudaGetErrorString(cudaError_t e);
cudaError_t cudaGetLastError();
cudaError_t cudaGetDeviceCount(int* count);
cudaError_t cudaGetDevice(int* device);
cudaError_t cudaSetDevice(int device);
cudaError_t cudaGetDeviceProperties(cudaDeviceProp* p, int device);
cudaError_t cudaDeviceGetDefaultMemPool(cudaMemPool_t* pool, int device);
cudaError_t cudaMemPoolSetAttribute(cudaMemPool_t pool, cudaMemPoolAttr attr, void* value);
cudaError_t cudaMemPoolGetAttribute(cudaMemPool_t pool, cudaMemPoolAttr attr, void* value);
cudaError_t cudaMalloc(void** p, size_t bytes);
cudaError_t cudaFree(void* p);
cudaError_t cudaMallocAsync(void** p, size_t bytes, cudaStream_t stream);
cudaError_t cudaFreeAsync(void* p, cudaStream_t stream);
cudaError_t cudaMemcpy(void* dst, const void* src, size_t bytes, cudaMemcpyKind kind);
cudaError_t cudaMemcpyAsync(void* dst, const void* src, size_t bytes, cudaMemcpyKind kind,
                            cudaStream_t stream);
cudaError_t cudaMemsetAsync(void* p, int value, size_t bytes, cudaStream_t stream);
cudaError_t cudaDeviceSynchronize();
cudaError_t cudaStreamSynchronize(cudaStream_t stream);
template <typename Kernel>
cudaError_t cudaFuncGetAttributes(cudaFuncAttributes* attributes, Kernel*) {
  attributes->maxThreadsPerBlock = 1024;
  return cudaSuccess;
}

namespace dama::cuda_emulation {

// Whether [p, p + bytes) lies inside one device allocation (the device memory of cub's stand-in).
bool is_device_range(const void* p, size_t bytes);
void fail(const char* what);  // a kernel's misuse of the device language: prints, aborts

struct ThreadPosition {
  uint3 thread, block;
  dim3 block_dim, grid_dim;
};
const ThreadPosition& position();  // of the running fiber

enum class BlockOp { kSync, kSyncCount };
enum class WarpOp { kAny, kShflDown };
int block_collective(BlockOp op, int predicate);
uint64_t warp_collective(WarpOp op, unsigned mask, uint64_t value, int delta);

// Runs body(context) once per thread of every block of the grid.
cudaError_t launch(dim3 grid, dim3 block, void (*body)(void*), void* context);

}  // namespace dama::cuda_emulation

#define threadIdx (::dama::cuda_emulation::position().thread)
#define blockIdx (::dama::cuda_emulation::position().block)
#define blockDim (::dama::cuda_emulation::position().block_dim)
#define gridDim (::dama::cuda_emulation::position().grid_dim)

using std::max;
using std::min;

inline void __syncthreads() {
  dama::cuda_emulation::block_collective(dama::cuda_emulation::BlockOp::kSync, 0);
}
inline int __syncthreads_count(int predicate) {
  return dama::cuda_emulation::block_collective(dama::cuda_emulation::BlockOp::kSyncCount,
                                                predicate != 0);
}
inline int __any_sync(unsigned mask, int predicate) {
  return static_cast<int>(dama::cuda_emulation::warp_collective(dama::cuda_emulation::WarpOp::kAny,
                                                                mask, predicate != 0, 0));
}
template <typename T>
T __shfl_down_sync(unsigned mask, T value, unsigned delta, int width = 32) {
  static_assert(std::is_trivially_copyable<T>::value && sizeof(T) <= 8, "a register value");
  if (width != 32) dama::cuda_emulation::fail("__shfl_down_sync: only width 32 is emulated");
  uint64_t bits = 0;
  std::memcpy(&bits, &value, sizeof value);
  bits = dama::cuda_emulation::warp_collective(dama::cuda_emulation::WarpOp::kShflDown, mask, bits,
                                               static_cast<int>(delta));
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

// One block runs at a time, its threads switched only at collectives: a read-modify-write is
// atomic as it stands.
template <typename T>
T atomicAdd(T* address, T value) {
  const T old = *address;
  *address = old + value;
  return old;
}
inline int atomicMax(int* address, int value) {
  const int old = *address;
  *address = std::max(old, value);
  return old;
}
inline unsigned __float_as_uint(float x) {
  unsigned bits;
  std::memcpy(&bits, &x, sizeof bits);
  return bits;
}
inline float __int_as_float(int bits) {
  float x;
  std::memcpy(&x, &bits, sizeof x);
  return x;
}

// NOLINTEND(bugprone-reserved-identifier)

namespace dama {

// The emulation's stand-in for src/dama/render/cuda/launch.h's: the arguments converted to the
// kernel's parameters once, as a launch does, then the kernel run for every thread.
template <typename... Params, typename... Args>
void launch_kernel(void (*kernel)(Params...), dim3 grid, dim3 block, cudaStream_t, Args&&... args) {
  static_assert(sizeof...(Params) == sizeof...(Args), "one argument per kernel parameter");
  struct Call {
    void (*kernel)(Params...);
    std::tuple<std::decay_t<Params>...> params;
  } call{kernel, std::tuple<std::decay_t<Params>...>(std::forward<Args>(args)...)};
  cuda_emulation::launch(
      grid, block,
      [](void* context) {
        Call& c = *static_cast<Call*>(context);
        std::apply(c.kernel, c.params);
      },
      &call);
}

}  // namespace dama

// The host emulation of the CUDA runtime (cuda_runtime.h, cub/cub.cuh) against what CUDA
// specifies for each thing dama's kernels use, on small kernels with known answers; and the
// faults it must report rather than hide.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cub/cub.cuh>
#include <vector>

#include "cuda_runtime.h"
#include "dama/render/cuda/launch.h"
#include "dama/render/cuda/raster_cuda.h"

namespace {

using dama::launch_kernel;

template <typename T>
T* device_copy(const std::vector<T>& host) {
  void* p = nullptr;
  EXPECT_EQ(cudaMalloc(&p, host.size() * sizeof(T)), cudaSuccess);
  EXPECT_EQ(cudaMemcpy(p, host.data(), host.size() * sizeof(T), cudaMemcpyHostToDevice),
            cudaSuccess);
  return static_cast<T*>(p);
}

template <typename T>
std::vector<T> host_copy(const T* device, size_t n) {
  std::vector<T> host(n);
  EXPECT_EQ(cudaMemcpy(host.data(), device, n * sizeof(T), cudaMemcpyDeviceToHost), cudaSuccess);
  return host;
}

__global__ void shuffle_kernel(int delta, double* out) {
  const int t = threadIdx.x;
  out[t] = __shfl_down_sync(0xffffffffu, 1000.0 * blockIdx.x + t, delta);
}

__global__ void warp_sum_kernel(float* out) {
  float v = static_cast<float>(threadIdx.x);
  for (int offset = 16; offset > 0; offset /= 2) v += __shfl_down_sync(0xffffffffu, v, offset);
  out[threadIdx.x] = v;
}

__global__ void any_kernel(int* out) {
  const int t = threadIdx.y * blockDim.x + threadIdx.x;
  out[t] = __any_sync(0xffffffffu, t == 37 || t == 38);
}

// Threads past `live` return at once; the others count themselves at the barrier and reverse
// the block through shared memory.
__global__ void barrier_kernel(int live, int* counts, int* reversed) {
  __shared__ int staged[256];
  const int t = threadIdx.x;
  if (t >= live) return;
  staged[t] = 10 * t + static_cast<int>(blockIdx.x);
  counts[blockIdx.x * 256 + t] = __syncthreads_count(t % 3 == 0);
  reversed[blockIdx.x * 256 + t] = staged[live - 1 - t];
}

__global__ void atomic_kernel(double* sum, int* biggest) {
  const int t = blockIdx.x * blockDim.x + threadIdx.x;
  atomicAdd(sum, 0.5);
  atomicMax(biggest, t);
}

__global__ void divergent_barrier_kernel() {
  if (threadIdx.x < 64) __syncthreads();
}

__global__ void mixed_barriers_kernel() {
  if (threadIdx.x < 64) {
    __syncthreads();
  } else {
    __syncthreads_count(1);
  }
}

__global__ void divergent_warp_kernel(int* out) {
  int v = 1;
  if (threadIdx.x < 16) v = __shfl_down_sync(0xffffffffu, v, 1);
  __syncthreads();
  out[threadIdx.x] = v;
}

__global__ void empty_kernel() {}

TEST(CudaEmulation, ShuffleDownTakesTheLaneDeltaAboveOrKeepsItsOwn) {
  double* out = device_copy(std::vector<double>(128, NAN));
  for (int delta : {1, 5, 16, 31}) {
    launch_kernel(shuffle_kernel, 2, 64, nullptr, delta, out);
    ASSERT_EQ(cudaGetLastError(), cudaSuccess);
    const std::vector<double> got = host_copy(out, 64);
    for (int t = 0; t < 64; ++t) {
      const int lane = t % 32, source = lane + delta < 32 ? t + delta : t;
      EXPECT_EQ(got[t], 1000.0 + source) << "thread " << t << ", delta " << delta;
    }
  }
  cudaFree(out);
}

TEST(CudaEmulation, ShuffleTreeSumsTheWarpIntoLaneZero) {
  float* out = device_copy(std::vector<float>(96, NAN));
  launch_kernel(warp_sum_kernel, 1, 96, nullptr, out);
  ASSERT_EQ(cudaGetLastError(), cudaSuccess);
  const std::vector<float> got = host_copy(out, 96);
  EXPECT_EQ(got[0], 496.f);         // 0 + … + 31
  EXPECT_EQ(got[32], 1520.f);       // 32 + … + 63
  EXPECT_EQ(got[64], 2544.f);       // 64 + … + 95
  EXPECT_EQ(got[31], 31.f * 32.f);  // lane 31 adds its own value at every step
  cudaFree(out);
}

TEST(CudaEmulation, AnyIsPerWarpOverA2DBlock) {
  int* out = device_copy(std::vector<int>(128, -1));
  launch_kernel(any_kernel, 1, dim3(16, 8), nullptr, out);  // warps of two rows of 16
  ASSERT_EQ(cudaGetLastError(), cudaSuccess);
  const std::vector<int> got = host_copy(out, 128);
  for (int t = 0; t < 128; ++t) EXPECT_EQ(got[t], t / 32 == 1 ? 1 : 0) << "thread " << t;
  cudaFree(out);
}

TEST(CudaEmulation, BarrierCountsTheLiveThreadsAndOrdersSharedMemory) {
  const int live = 200;
  const size_t threads = 3 * size_t{256};
  int* counts = device_copy(std::vector<int>(threads, -1));
  int* reversed = device_copy(std::vector<int>(threads, -1));
  launch_kernel(barrier_kernel, 3, 256, nullptr, live, counts, reversed);
  ASSERT_EQ(cudaGetLastError(), cudaSuccess);
  const std::vector<int> c = host_copy(counts, threads), r = host_copy(reversed, threads);
  for (int b = 0; b < 3; ++b) {
    for (int t = 0; t < 256; ++t) {
      EXPECT_EQ(c[b * 256 + t], t < live ? 67 : -1);  // 0, 3, …, 198
      EXPECT_EQ(r[b * 256 + t], t < live ? 10 * (live - 1 - t) + b : -1);
    }
  }
  cudaFree(counts);
  cudaFree(reversed);
}

TEST(CudaEmulation, AtomicsAccumulateOverEveryBlock) {
  double* sum = device_copy(std::vector<double>{0});
  int* biggest = device_copy(std::vector<int>{-1});
  launch_kernel(atomic_kernel, dim3(3, 2), 128, nullptr, sum, biggest);
  ASSERT_EQ(cudaGetLastError(), cudaSuccess);
  EXPECT_EQ(host_copy(sum, 1)[0], 0.5 * 6 * 128);
  EXPECT_EQ(host_copy(biggest, 1)[0], 2 * 128 + 127);  // blockIdx.x ≤ 2, blockIdx.y not counted
  cudaFree(sum);
  cudaFree(biggest);
}

TEST(CudaEmulation, ReportsBarriersThatNotEveryThreadReaches) {
  launch_kernel(divergent_barrier_kernel, 1, 128, nullptr);
  // The threads past 64 end, as CUDA lets them: the barrier waits for the live ones only.
  EXPECT_EQ(cudaGetLastError(), cudaSuccess);
  launch_kernel(mixed_barriers_kernel, 1, 128, nullptr);
  EXPECT_EQ(cudaGetLastError(), cudaErrorLaunchFailure);
  int* out = device_copy(std::vector<int>(64, 0));
  launch_kernel(divergent_warp_kernel, 1, 64, nullptr, out);
  EXPECT_EQ(cudaGetLastError(), cudaErrorLaunchFailure);
  EXPECT_EQ(cudaGetLastError(), cudaSuccess);  // read once, as CUDA's launch errors
  cudaFree(out);
}

TEST(CudaEmulation, RefusesTheLaunchConfigurationsCudaRefuses) {
  launch_kernel(empty_kernel, 0, 256, nullptr);
  EXPECT_EQ(cudaGetLastError(), cudaErrorInvalidConfiguration);
  launch_kernel(empty_kernel, 1, 2048, nullptr);
  EXPECT_EQ(cudaGetLastError(), cudaErrorInvalidConfiguration);
  launch_kernel(empty_kernel, 1, dim3(16, 16), nullptr);
  EXPECT_EQ(cudaGetLastError(), cudaSuccess);
}

TEST(CudaEmulation, DeviceMemoryIsCheckedAndStartsAsGarbage) {
  void* p = nullptr;
  ASSERT_EQ(cudaMalloc(&p, 4 * sizeof(float)), cudaSuccess);
  std::vector<float> host(4, 0.f);
  ASSERT_EQ(cudaMemcpy(host.data(), p, 4 * sizeof(float), cudaMemcpyDeviceToHost), cudaSuccess);
  for (float x : host) EXPECT_TRUE(std::isnan(x));
  EXPECT_EQ(cudaMemcpy(host.data(), p, 5 * sizeof(float), cudaMemcpyDeviceToHost),
            cudaErrorInvalidValue);  // past the allocation
  EXPECT_EQ(cudaMemcpy(host.data(), p, sizeof(float), cudaMemcpyHostToDevice),
            cudaErrorInvalidValue);  // the direction reversed
  EXPECT_EQ(cudaMemsetAsync(host.data(), 0, sizeof(float), nullptr), cudaErrorInvalidValue);
  EXPECT_EQ(cudaFree(host.data()), cudaErrorInvalidValue);
  EXPECT_EQ(cudaFree(p), cudaSuccess);
  EXPECT_EQ(cudaFree(p), cudaErrorInvalidValue);  // freed twice
  cudaGetLastError();
}

TEST(CudaEmulation, CubScanAndStableRadixSortOverTheGivenBits) {
  const std::vector<int64_t> counts = {3, 0, 2, 5};
  int64_t* in = device_copy(counts);
  int64_t* out = device_copy(std::vector<int64_t>(4, -1));
  size_t bytes = 0;
  ASSERT_EQ(cub::DeviceScan::InclusiveSum(nullptr, bytes, in, out, 4), cudaSuccess);
  ASSERT_GT(bytes, 0u);
  void* temp = nullptr;
  ASSERT_EQ(cudaMalloc(&temp, bytes), cudaSuccess);
  ASSERT_EQ(cub::DeviceScan::InclusiveSum(temp, bytes, in, out, 4), cudaSuccess);
  EXPECT_EQ(host_copy(out, 4), (std::vector<int64_t>{3, 3, 5, 10}));

  // Bits 4..7 decide; keys equal there keep their order whatever their other bits.
  const std::vector<uint64_t> keys = {0x1f3, 0x020, 0x215, 0x010, 0x111, 0x02f};
  uint64_t* k_in = device_copy(keys);
  uint64_t* k_out = device_copy(std::vector<uint64_t>(6, 0));
  int32_t* v_in = device_copy(std::vector<int32_t>{0, 1, 2, 3, 4, 5});
  int32_t* v_out = device_copy(std::vector<int32_t>(6, -1));
  ASSERT_EQ(cub::DeviceRadixSort::SortPairs(temp, bytes, k_in, k_out, v_in, v_out, 6, 4, 8),
            cudaSuccess);
  EXPECT_EQ(host_copy(v_out, 6), (std::vector<int32_t>{2, 3, 4, 1, 5, 0}));
  EXPECT_EQ(host_copy(k_out, 6)[0], 0x215u);
  for (void* p : std::vector<void*>{in, out, temp, k_in, k_out, v_in, v_out}) cudaFree(p);
}

// The rasterizer's buffers come from the stream-ordered pool, and every frame synchronises: with
// CUDA's default threshold the pool would hand its memory back to the driver at each frame.
TEST(CudaRasterizerOnEmulation, KeepsItsPoolMemoryFromTheFirstFrame) {
  cudaMemPool_t pool = nullptr;
  ASSERT_EQ(cudaDeviceGetDefaultMemPool(&pool, 0), cudaSuccess);
  uint64_t threshold = 1;
  ASSERT_EQ(cudaMemPoolGetAttribute(pool, cudaMemPoolAttrReleaseThreshold, &threshold),
            cudaSuccess);
  ASSERT_EQ(threshold, 0u);  // as CUDA starts, and nothing here has asked for more yet

  namespace cpu = dama::render::cpu;
  float* means = device_copy(std::vector<float>{0, 0, 2});
  float* quats = device_copy(std::vector<float>{1, 0, 0, 0});
  float* scales = device_copy(std::vector<float>{0.5f, 0.5f});
  float* opacities = device_copy(std::vector<float>{0.5f});
  float* colours = device_copy(std::vector<float>{1, 0.5f, 0.25f});
  const int side = 8, pixels = side * side;
  std::vector<float*> outputs;
  for (int n : {3 * pixels, pixels, pixels, 3 * pixels, pixels, pixels}) {
    outputs.push_back(device_copy(std::vector<float>(n, 0.f)));
  }
  int32_t* last = device_copy(std::vector<int32_t>(pixels, 0));
  cpu::CameraParams cam{};
  const double K[9] = {8, 0, 4, 0, 8, 4, 0, 0, 1}, R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::copy(K, K + 9, cam.K);
  std::copy(R, R + 9, cam.R);
  cam.width = cam.height = side;
  cam.near_plane = 0.01;
  cam.far_plane = 100;
  const auto state = dama::render::cuda::forward<float>(
      {means, quats, scales, opacities, colours, 1, 3}, cam,
      {outputs[0], outputs[1], outputs[2], outputs[3], outputs[4], outputs[5], last});
  ASSERT_EQ(cudaMemPoolGetAttribute(pool, cudaMemPoolAttrReleaseThreshold, &threshold),
            cudaSuccess);
  EXPECT_EQ(threshold, UINT64_MAX);
  EXPECT_GT(host_copy(outputs[1], pixels)[4 * side + 4], 0.4f);  // the splat drawn at the centre
  for (float* p : outputs) cudaFree(p);
  for (float* p : {means, quats, scales, opacities, colours}) cudaFree(p);
  cudaFree(last);
}

}  // namespace

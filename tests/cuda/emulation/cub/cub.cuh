#pragma once
// The host emulation's stand-in for the CUB device algorithms dama's kernels use (see
// ../cuda_runtime.h): the same calls, the same two-phase temporary storage protocol (a null
// storage pointer asks for its size), the same results. Input and output must be device memory.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <vector>

#include "cuda_runtime.h"

namespace cub {
namespace emulation {

constexpr size_t kTempBytes = 256;

// Phase one of CUB's protocol; false when the call only asked for its storage size.
inline bool has_storage(void* temp, size_t& temp_bytes) {
  if (temp == nullptr) {
    temp_bytes = kTempBytes;
    return false;
  }
  if (temp_bytes < kTempBytes || !dama::cuda_emulation::is_device_range(temp, temp_bytes)) {
    dama::cuda_emulation::fail("cub: temporary storage smaller than asked or not device memory");
  }
  return true;
}

template <typename T>
bool on_device(const T* p, int64_t n) {
  return n == 0 || dama::cuda_emulation::is_device_range(p, static_cast<size_t>(n) * sizeof(T));
}

}  // namespace emulation

struct DeviceScan {
  template <typename In, typename Out>
  static cudaError_t InclusiveSum(void* temp, size_t& temp_bytes, const In* in, Out* out, int64_t n,
                                  cudaStream_t = nullptr) {
    if (!emulation::has_storage(temp, temp_bytes)) return cudaSuccess;
    if (!emulation::on_device(in, n) || !emulation::on_device(out, n)) return cudaErrorInvalidValue;
    std::partial_sum(in, in + n, out);
    return cudaSuccess;
  }
};

struct DeviceRadixSort {
  // Stable ascending sort of the pairs by bits [begin_bit, end_bit) of the keys alone.
  template <typename Key, typename Value>
  static cudaError_t SortPairs(void* temp, size_t& temp_bytes, const Key* keys_in, Key* keys_out,
                               const Value* values_in, Value* values_out, int64_t n,
                               int begin_bit = 0, int end_bit = sizeof(Key) * 8,
                               cudaStream_t = nullptr) {
    if (!emulation::has_storage(temp, temp_bytes)) return cudaSuccess;
    if (!emulation::on_device(keys_in, n) || !emulation::on_device(keys_out, n) ||
        !emulation::on_device(values_in, n) || !emulation::on_device(values_out, n) ||
        begin_bit < 0 || end_bit > static_cast<int>(sizeof(Key) * 8) || begin_bit >= end_bit) {
      return cudaErrorInvalidValue;
    }
    const int width = end_bit - begin_bit;
    const Key mask =
        width == static_cast<int>(sizeof(Key) * 8) ? ~Key(0) : (Key(1) << width) - Key(1);
    auto digits = [&](int64_t i) { return (keys_in[i] >> begin_bit) & mask; };
    std::vector<int64_t> order(static_cast<size_t>(n));
    std::iota(order.begin(), order.end(), int64_t{0});
    std::stable_sort(order.begin(), order.end(),
                     [&](int64_t a, int64_t b) { return digits(a) < digits(b); });
    for (int64_t i = 0; i < n; ++i) {
      keys_out[i] = keys_in[order[i]];
      values_out[i] = values_in[order[i]];
    }
    return cudaSuccess;
  }
};

}  // namespace cub

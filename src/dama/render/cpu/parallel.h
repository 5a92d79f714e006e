#pragma once
// The CPU kernels' two parallel primitives: libtorch's intra-op pool in dama, std::thread in the
// standalone kernel library (DAMA_RASTER_STANDALONE: the CUDA kernel checks, built without
// libtorch on machines that have none).
#include <cstdint>

#if defined(DAMA_RASTER_STANDALONE)
#include <algorithm>
#include <thread>
#include <vector>
#else
#include <ATen/Parallel.h>
#endif

namespace dama::render::cpu {

inline int64_t worker_threads() {
#if defined(DAMA_RASTER_STANDALONE)
  return std::max(1u, std::thread::hardware_concurrency());
#else
  return at::get_num_threads();
#endif
}

// f(begin, end) over chunks of [begin, end) of at least `grain` indices, on all workers.
template <typename F>
void parallel_for(int64_t begin, int64_t end, int64_t grain, const F& f) {
#if defined(DAMA_RASTER_STANDALONE)
  if (end <= begin) return;
  const int64_t chunks = std::min(worker_threads(), (end - begin + grain - 1) / grain);
  if (chunks <= 1) return f(begin, end);
  const int64_t step = (end - begin + chunks - 1) / chunks;
  std::vector<std::thread> threads;
  for (int64_t b = begin; b < end; b += step) {
    threads.emplace_back([&f, b, step, end] { f(b, std::min(end, b + step)); });
  }
  for (auto& t : threads) t.join();
#else
  at::parallel_for(begin, end, grain, f);
#endif
}

}  // namespace dama::render::cpu

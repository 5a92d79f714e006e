// CUDA rasterizer forward and forward + backward timings on the opaque body scene of
// bench_rasterizer.cpp (surfels with o = 0.999 tiling a standing figure, 3 channels). Plain C++
// without Google Benchmark, so that it builds on a GPU machine with only a compiler and nvcc.
//   bench_cuda_rasterizer [--json FILE] [RES:SURFELS ...]   (default 256:20000 512:50000
//   1024:200000)
// Prints the median of 30 runs after 5 warm-up runs; exit 77 without a usable GPU.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "cuda/kernel_runs.h"

namespace {

using namespace dama::cuda_checks;
using Clock = std::chrono::steady_clock;

double median_ms(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  std::string json_path;
  std::vector<std::pair<int, int>> sizes;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0 && i + 1 < argc) {
      json_path = argv[++i];
    } else {
      int res = 0, count = 0;
      if (std::sscanf(argv[i], "%d:%d", &res, &count) != 2 || res < 1 || count < 1) {
        std::fprintf(stderr, "bench_cuda_rasterizer: bad size '%s' (RES:SURFELS)\n", argv[i]);
        return 2;
      }
      sizes.push_back({res, count});
    }
  }
  if (sizes.empty()) sizes = {{256, 20000}, {512, 50000}, {1024, 200000}};
  std::string why;
  if (!dama::render::cuda::device_available(&why)) {
    std::printf("bench_cuda_rasterizer: no GPU, skipped (%s)\n", why.c_str());
    return 77;
  }
  const std::string device = dama::render::cuda::device_name();
  std::printf("bench_cuda_rasterizer on %s\n", device.c_str());
  std::string json = "{\"device\": \"" + device + "\", \"runs\": [";
  for (size_t k = 0; k < sizes.size(); ++k) {
    const auto [res, count] = sizes[k];
    const Scene scene = body_scene(count);
    const CameraParams cam = look_at({0.4, 1.0, 2.0}, {0, 0.9, 0}, 50, res, res);
    const Cotangents cot = random_cotangents(cam, scene.channels, 5);
    DeviceRun<float> d(scene, cam, cot);
    std::vector<double> forward_ms, total_ms;
    dama::render::cuda::ForwardStats stats;
    for (int it = 0; it < 35; ++it) {
      const auto t0 = Clock::now();
      const auto state = d.forward(cam, &stats);  // synchronises
      const auto t1 = Clock::now();
      d.backward(*state, cam);  // synchronises
      const auto t2 = Clock::now();
      if (it < 5) continue;
      forward_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      total_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
    }
    const double f = median_ms(forward_ms), t = median_ms(total_ms);
    std::printf(
        "%4d² %7lld surfels (%lld visible, %lld tile entries): forward %.3f ms, "
        "forward + backward %.3f ms\n",
        res, static_cast<long long>(scene.count()), static_cast<long long>(stats.visible_splats),
        static_cast<long long>(stats.tile_entries), f, t);
    json += std::string(k ? ", " : "") + "{\"resolution\": " + std::to_string(res) +
            ", \"surfels\": " + std::to_string(scene.count()) +
            ", \"forward_ms\": " + std::to_string(f) +
            ", \"forward_backward_ms\": " + std::to_string(t) + "}";
  }
  json += "]}\n";
  if (!json_path.empty()) std::ofstream(json_path) << json;
  return 0;
}

// The CUDA rasterizer kernels against the CPU kernels on the rasterizer's test scenes, in float32
// and (three of them) float64 (and the anchored-to-world kernels against their CPU loop on
// random problems): forward features, alpha, depth and normals within 1e-5, every gradient
// within 1e-4, both relative to the largest magnitude of the CPU array, and every element within
// 1e-3 of itself plus 1e-6 of that magnitude; equal visible splats, (tile, splat) pairs and last
// contributors. The outputs start as NaN, so an element the kernels do not write fails. Plain C++
// without libtorch or GoogleTest, so that it builds on a GPU machine with only a compiler and nvcc.
//   test_cuda_kernels [--json FILE] [--body RES:SURFELS ...]   (--body: one more case, the opaque
//   body of that many surfels at RES², as the benchmark's scenes)
// Exit 0: every case passed; 1: a case failed; 77: no usable GPU (CTest's skip code).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <string>
#include <vector>

#include "cuda/anchor_runs.h"
#include "cuda/kernel_runs.h"

namespace {

using namespace dama::cuda_checks;

constexpr int kSkip = 77;
constexpr double kForwardTolerance = 1e-5;
constexpr double kGradientTolerance = 1e-4;

struct Case {
  std::string name;
  Scene scene;
  CameraParams cam;
  bool float64 = false;  // the kernels' double instantiations (libtorch's float64 tensors)
};

std::vector<Case> cases() {
  std::vector<Case> out;
  const V3 eye{0.3, -0.2, 3.0};
  auto add_random = [&](const std::string& name, RandomSpec spec, int w, int h) {
    out.push_back({name, random_scene(spec, eye), look_at(eye, {0, 0, 0}, 50, w, h, 0.13, -0.07)});
  };
  RandomSpec spec;
  add_random("random 300 splats, 64x48", spec, 64, 48);
  spec.count = 2000;
  spec.seed = 2;
  add_random("random 2000 splats, 257x131", spec, 257, 131);
  RandomSpec opaque;
  opaque.count = 3000;
  opaque.opacity_lo = 0.9;
  opaque.opacity_hi = 0.999;
  opaque.seed = 3;
  add_random("opaque layers (early stop), 200x200", opaque, 200, 200);
  RandomSpec tiny;
  tiny.count = 400;
  tiny.scale_lo = 0.001;
  tiny.scale_hi = 0.004;
  tiny.edge_on = 0.3;
  tiny.seed = 4;
  add_random("sub-pixel and edge-on splats, 96x96", tiny, 96, 96);
  for (int channels : {1, 4, 7, 10, 32}) {
    RandomSpec c;
    c.channels = channels;
    c.seed = 10 + channels;
    add_random("random, " + std::to_string(channels) + " channels, 80x60", c, 80, 60);
  }
  RandomSpec one;
  one.seed = 5;
  add_random("one pixel", one, 1, 1);
  RandomSpec none;
  none.count = 0;
  add_random("no splats", none, 33, 17);
  Scene body = body_scene(20000);
  out.push_back({"opaque body, 20k surfels, 256x256", body,
                 look_at({0.4, 1.0, 2.0}, {0, 0.9, 0}, 50, 256, 256)});
  // Anti-aliased (dama's default render): the kernels scale each opacity by the factor.
  for (size_t k : {size_t{3}, out.size() - 1}) {
    Case aa = out[k];
    aa.name += ", anti-aliased";
    aa.cam.antialias_variance = 3.0 / 8;
    out.push_back(aa);
  }
  for (size_t k : {size_t{0}, size_t{2}, out.size() - 1}) {
    Case f64 = out[k];
    f64.name += ", float64";
    f64.float64 = true;
    out.push_back(f64);
  }
  return out;
}

// Elements outside |a − b| ≤ 1e-3 |b| + 1e-6 max |b|: catches small elements that are wrong
// although tiny against the array's largest.
int64_t elements_off(const std::vector<float>& a, const std::vector<float>& b) {
  double scale = 0;
  for (float x : b) scale = std::isfinite(x) ? std::max(scale, std::fabs(double(x))) : scale;
  int64_t off = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    const double d = std::fabs(double(a[i]) - b[i]);
    off += !(d <= 1e-3 * std::fabs(double(b[i])) + 1e-6 * scale) ? 1 : 0;
  }
  return off;
}

template <typename T>
int64_t mismatches(const std::vector<T>& a, const std::vector<T>& b) {
  int64_t n = 0;
  for (size_t i = 0; i < b.size(); ++i) n += a[i] != b[i] ? 1 : 0;
  return n;
}

std::string number(double x) {  // JSON: null for what JSON cannot hold
  if (!std::isfinite(x)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3e", x);
  return buf;
}

struct Check {
  std::string name;
  const std::vector<float>* got;
  const std::vector<float>* want;
  double tolerance;
};

// Prints and scores each array against its tolerance (arrays the case has not: skipped);
// appends their JSON members to `json`.
bool score(const std::vector<Check>& checks, std::string& json) {
  bool ok = true;
  for (const Check& k : checks) {
    if (k.want->empty() && k.got->empty()) continue;
    const double error = scale_error(*k.got, *k.want);
    const int64_t off = elements_off(*k.got, *k.want);
    const bool pass = error <= k.tolerance && off == 0;
    ok = ok && pass;
    std::printf("    %-14s %.3g (tolerance %.0e), %lld elements off %s\n", k.name.c_str(), error,
                k.tolerance, static_cast<long long>(off), pass ? "ok" : "FAILED");
    json += ", \"" + k.name + "\": {\"error\": " + number(error) +
            ", \"elements_off\": " + std::to_string(off) + "}";
  }
  return ok;
}

// Prints and scores one case; appends its JSON object to `json`.
bool check_case(const Case& c, const Run& got, const Run& ref, std::string& json) {
  const std::vector<Check> checks = {
      {"features", &got.features, &ref.features, kForwardTolerance},
      {"alpha", &got.alpha, &ref.alpha, kForwardTolerance},
      {"depth", &got.depth, &ref.depth, kForwardTolerance},
      {"normals", &got.normals, &ref.normals, kForwardTolerance},
      {"d_means", &got.d_means, &ref.d_means, kGradientTolerance},
      {"d_quats", &got.d_quats, &ref.d_quats, kGradientTolerance},
      {"d_scales", &got.d_scales, &ref.d_scales, kGradientTolerance},
      {"d_opacities", &got.d_opacities, &ref.d_opacities, kGradientTolerance},
      {"d_features", &got.d_features, &ref.d_features, kGradientTolerance},
  };
  const int64_t last_off = mismatches(got.last, ref.last);
  const int64_t median_off = mismatches(got.median, ref.median);
  bool ok = got.visible == ref.visible && got.entries == ref.entries && last_off == 0;
  std::printf(
      "%-40s visible %lld/%lld, entries %lld/%lld, last contributor differs at %lld px, "
      "median depth at %lld px\n",
      c.name.c_str(), static_cast<long long>(got.visible), static_cast<long long>(ref.visible),
      static_cast<long long>(got.entries), static_cast<long long>(ref.entries),
      static_cast<long long>(last_off), static_cast<long long>(median_off));
  json += "{\"name\": \"" + c.name + "\", \"visible\": [" + std::to_string(got.visible) + ", " +
          std::to_string(ref.visible) + "], \"entries\": [" + std::to_string(got.entries) + ", " +
          std::to_string(ref.entries) + "], \"last_mismatches\": " + std::to_string(last_off) +
          ", \"median_mismatches\": " + std::to_string(median_off);
  ok = score(checks, json) && ok;
  json += std::string(", \"passed\": ") + (ok ? "true" : "false") + "}";
  return ok;
}

// The anchored-to-world kernels: CUDA against the CPU loop on one random problem.
bool check_anchor_case(const std::string& name, const AnchorProblem& p, std::string& json) {
  const AnchorRun got = run_anchor_cuda(p), ref = run_anchor_cpu(p);
  const std::vector<Check> checks = {
      {"means", &got.means, &ref.means, kForwardTolerance},
      {"quats", &got.quats, &ref.quats, kForwardTolerance},
      {"d_bary_logits", &got.d_bary_logits, &ref.d_bary_logits, kGradientTolerance},
      {"d_offset_raw", &got.d_offset_raw, &ref.d_offset_raw, kGradientTolerance},
      {"d_rot_rel", &got.d_rot_rel, &ref.d_rot_rel, kGradientTolerance},
  };
  std::printf("%s\n", name.c_str());
  json += "{\"name\": \"" + name + "\"";
  const bool ok = score(checks, json);
  json += std::string(", \"passed\": ") + (ok ? "true" : "false") + "}";
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  std::string json_path;
  std::vector<Case> all = cases();
  for (int i = 1; i < argc; ++i) {
    int res = 0, count = 0;
    if (std::strcmp(argv[i], "--json") == 0 && i + 1 < argc) {
      json_path = argv[++i];
    } else if (std::strcmp(argv[i], "--body") == 0 && i + 1 < argc &&
               std::sscanf(argv[i + 1], "%d:%d", &res, &count) == 2 && res > 0 && count > 0) {
      ++i;
      all.push_back({"opaque body, " + std::to_string(count) + " surfels, " + std::to_string(res) +
                         "x" + std::to_string(res),
                     body_scene(count), look_at({0.4, 1.0, 2.0}, {0, 0.9, 0}, 50, res, res)});
    } else {
      std::fprintf(stderr,
                   "test_cuda_kernels: unknown argument '%s' (--json FILE, --body RES:SURFELS)\n",
                   argv[i]);
      return 2;
    }
  }
  std::string why;
  if (!dama::render::cuda::device_available(&why)) {
    std::printf("test_cuda_kernels: no GPU, skipped (%s)\n", why.c_str());
    return kSkip;
  }
  std::printf("test_cuda_kernels on %s\n", dama::render::cuda::device_name().c_str());
  bool all_ok = true;
  std::string json = "{\"device\": \"" + dama::render::cuda::device_name() + "\", \"cases\": [";
  int index = 0;
  for (const Case& c : all) {
    const Cotangents cot = random_cotangents(c.cam, c.scene.channels, 99 + index);
    const Run ref = c.float64 ? run_cpu<double>(c.scene, c.cam, cot) : run_cpu(c.scene, c.cam, cot);
    if (index) json += ", ";
    try {
      const Run got =
          c.float64 ? run_cuda<double>(c.scene, c.cam, cot) : run_cuda(c.scene, c.cam, cot);
      all_ok = check_case(c, got, ref, json) && all_ok;
    } catch (const std::exception& e) {
      std::printf("%-40s FAILED: %s\n", c.name.c_str(), e.what());
      json += "{\"name\": \"" + c.name + "\", \"passed\": false}";
      all_ok = false;
    }
    ++index;
  }
  const struct {
    const char* name;
    bool lifted, positive;
  } anchor_cases[] = {{"anchor map, positive offsets, 20k Gaussians", true, true},
                      {"anchor map, signed offsets, 20k Gaussians", true, false},
                      {"anchor map, surface points, 20k Gaussians", false, true}};
  for (const auto& a : anchor_cases) {
    json += ", ";
    try {
      all_ok =
          check_anchor_case(a.name, random_anchor_problem(20000, a.lifted, a.positive, 31), json) &&
          all_ok;
    } catch (const std::exception& e) {
      std::printf("%-40s FAILED: %s\n", a.name, e.what());
      json += std::string("{\"name\": \"") + a.name + "\", \"passed\": false}";
      all_ok = false;
    }
  }
  json += std::string("], \"passed\": ") + (all_ok ? "true" : "false") + "}\n";
  if (!json_path.empty()) std::ofstream(json_path) << json;
  std::printf("test_cuda_kernels: %s\n", all_ok ? "all cases passed" : "FAILED");
  return all_ok ? 0 : 1;
}

#include "dama/body/builtin_cache.h"

#include <ATen/ATen.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "dama/body/builtin.h"
#include "dama/body/skeleton.h"
#include "dama/core/log.h"
#include "dama/io/npz.h"

namespace dama::body::builtin_cache {
namespace {

namespace fs = std::filesystem;

std::string hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

fs::path cache_root() {
  if (const char* dir = std::getenv("DAMA_CACHE_DIR")) {
    const std::string d = dir;
    if (d.empty() || d == "off" || d == "0") return {};
    return d;
  }
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return fs::path(xdg) / "dama";
  if (const char* home = std::getenv("HOME"); home && *home) {
    return fs::path(home) / ".cache" / "dama";
  }
  return {};
}

}  // namespace

void Fingerprint::add(const void* data, size_t bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < bytes; ++i) {
    hash_ ^= p[i];
    hash_ *= 1099511628211ull;
  }
}

fs::path entry_path(int64_t target_faces, uint64_t fingerprint) {
  const fs::path root = cache_root();
  if (root.empty()) return {};
  return root / ("builtin_body_" + std::to_string(target_faces) + "_" + hex(fingerprint) + ".npz");
}

bool load(const fs::path& path, uint64_t fingerprint, LbsData& out) {
  if (path.empty() || !fs::is_regular_file(path)) return false;
  try {
    const io::Npz npz = io::read_npz(path);
    const auto fp = npz.strings.find("fingerprint");
    if (fp == npz.strings.end() || fp->second != hex(fingerprint)) return false;
    LbsData d;
    d.name = "builtin";
    d.v_template = npz.get("v_template").to(at::kFloat);
    d.faces = npz.get("faces").to(at::kLong);
    d.weights = npz.get("weights").to(at::kFloat);
    d.shapedirs = npz.get("shapedirs").to(at::kFloat);
    d.joint_template = npz.get("joint_template").to(at::kFloat);
    d.joint_shapedirs = npz.get("joint_shapedirs").to(at::kFloat);
    const int64_t V = d.v_template.size(0);
    d.posedirs = at::sparse_coo_tensor(npz.get("posedirs_indices").to(at::kLong),
                                       npz.get("posedirs_values").to(at::kFloat),
                                       {9 * (kNumJoints - 1), 3 * V})
                     .coalesce();
    d.num_betas = kBuiltinNumBetas;
    d.num_expression = 0;
    d.parents = joint_parents();
    d.joint_names = joint_names();
    BodyModel check(d, path.string());  // validates every shape
    out = std::move(d);
    log_verbose("built-in body loaded from ", path.string());
    return true;
  } catch (const std::exception& e) {
    log_verbose("ignoring built-in body cache entry ", path.string(), ": ", e.what());
    return false;
  }
}

void store(const fs::path& path, uint64_t fingerprint, const LbsData& d) {
  if (path.empty()) return;
  try {
    io::Npz npz;
    npz.arrays["v_template"] = d.v_template.contiguous();
    npz.arrays["faces"] = d.faces.contiguous();
    npz.arrays["weights"] = d.weights.contiguous();
    npz.arrays["shapedirs"] = d.shapedirs.contiguous();
    npz.arrays["joint_template"] = d.joint_template.contiguous();
    npz.arrays["joint_shapedirs"] = d.joint_shapedirs.contiguous();
    const at::Tensor p = d.posedirs.coalesce();
    npz.arrays["posedirs_indices"] = p.indices().contiguous();
    npz.arrays["posedirs_values"] = p.values().contiguous();
    npz.strings["fingerprint"] = hex(fingerprint);
    io::write_npz(path, npz);  // atomic: concurrent writers leave one complete file
    log_verbose("built-in body cached in ", path.string());
  } catch (const std::exception& e) {
    log_verbose("could not cache the built-in body in ", path.string(), ": ", e.what());
  }
}

}  // namespace dama::body::builtin_cache

#pragma once
// On-disk cache of generated built-in body templates, so that separate processes (each test
// case, each CLI run) do not regenerate them. Internal to builtin.cpp.
//
// Location: $DAMA_CACHE_DIR, else $XDG_CACHE_HOME/dama, else $HOME/.cache/dama; DAMA_CACHE_DIR=off
// disables it. Entries are keyed by face count and a fingerprint of everything that shapes the
// template; a missing, unreadable or mismatching entry is simply regenerated.
#include <cstdint>
#include <filesystem>

#include "dama/body/body_model.h"

namespace dama::body::builtin_cache {

// Empty when caching is disabled or no cache folder can be determined.
std::filesystem::path entry_path(int64_t target_faces, uint64_t fingerprint);
// True and `out` filled when the entry exists and matches the fingerprint.
bool load(const std::filesystem::path& path, uint64_t fingerprint, LbsData& out);
// Best effort: failures are logged (verbose) and otherwise ignored.
void store(const std::filesystem::path& path, uint64_t fingerprint, const LbsData& data);

// 64-bit FNV-1a, for fingerprints.
class Fingerprint {
 public:
  void add(const void* data, size_t bytes);
  void add(double v) { add(&v, sizeof v); }
  void add(int64_t v) { add(&v, sizeof v); }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = 1469598103934665603ull;
};

}  // namespace dama::body::builtin_cache

#include "dama/render/cpu/raster_cpu.h"

#include "dama/render/cpu/lanes.h"
#include "dama/render/cpu/parallel.h"

#include <algorithm>
#include <atomic>
#include <cstring>
#include <vector>

#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#define DAMA_HAVE_AVX2_PATH 1
#else
#define DAMA_HAVE_AVX2_PATH 0
#endif

#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wpsabi"  // wide packs only live inside always-inlined code
#endif

namespace dama::render::cpu {
namespace {

// Runs task(i) for i in [0, count) on all intra-op threads, handing out indices dynamically (tiles
// differ a lot in cost). `make_worker` builds one per-thread state; task(state, i).
template <typename MakeWorker, typename Task>
void parallel_dynamic(int64_t count, const MakeWorker& make_worker, const Task& task) {
  if (count <= 0) return;
  const int64_t threads = std::min<int64_t>(worker_threads(), count);
  std::atomic<int64_t> next{0};
  parallel_for(0, threads, 1, [&](int64_t begin, int64_t end) {
    for (int64_t w = begin; w < end; ++w) {
      auto worker = make_worker();
      for (int64_t i = next.fetch_add(1); i < count; i = next.fetch_add(1)) task(worker, i);
    }
  });
}

struct TileBounds {
  int x0, y0, x1, y1;  // inclusive pixel bounds
};

TileBounds tile_bounds(const TileGrid& grid, int64_t tile) {
  const int tx = static_cast<int>(tile % grid.tiles_x);
  const int ty = static_cast<int>(tile / grid.tiles_x);
  TileBounds b;
  b.x0 = tx * grid.tile_size;
  b.y0 = ty * grid.tile_size;
  b.x1 = std::min(b.x0 + grid.tile_size, grid.width) - 1;
  b.y1 = std::min(b.y0 + grid.tile_size, grid.height) - 1;
  return b;
}

template <typename S>
void tile_rect(const ProjectedSplat<S>& s, const TileGrid& grid, int* tx0, int* ty0, int* tx1,
               int* ty1) {
  *tx0 = s.rect[0] / grid.tile_size;
  *ty0 = s.rect[1] / grid.tile_size;
  *tx1 = s.rect[2] / grid.tile_size;
  *ty1 = s.rect[3] / grid.tile_size;
}

uint32_t depth_key(float depth) {  // depth > 0: the IEEE bit pattern orders like the value
  uint32_t bits;
  std::memcpy(&bits, &depth, sizeof bits);
  return bits;
}

// Stable LSD radix sort of `ids` by `keys` (3 passes of 11 bits).
void radix_sort(std::vector<uint32_t>& keys, std::vector<int32_t>& ids) {
  const size_t n = keys.size();
  std::vector<uint32_t> keys_tmp(n);
  std::vector<int32_t> ids_tmp(n);
  constexpr int kBits = 11;
  constexpr uint32_t kBuckets = 1u << kBits;
  std::vector<uint32_t> histogram(kBuckets);
  for (int shift = 0; shift < 32; shift += kBits) {
    std::fill(histogram.begin(), histogram.end(), 0u);
    for (size_t i = 0; i < n; ++i) ++histogram[(keys[i] >> shift) & (kBuckets - 1)];
    uint32_t sum = 0;
    for (auto& h : histogram) {
      const uint32_t c = h;
      h = sum;
      sum += c;
    }
    for (size_t i = 0; i < n; ++i) {
      const uint32_t dst = histogram[(keys[i] >> shift) & (kBuckets - 1)]++;
      keys_tmp[dst] = keys[i];
      ids_tmp[dst] = ids[i];
    }
    keys.swap(keys_tmp);
    ids.swap(ids_tmp);
  }
}

// Per-thread state of the forward pass: one tile's pixel accumulators as structure of arrays with
// row stride tile_size (padded by one pack so that whole packs can be loaded and stored), plus
// per-lane buffers.
template <typename S>
struct ForwardScratch {
  using Int = typename Pack<S, 16>::Int;
  int P;
  std::vector<S> T, depth, median, done, normals, features;  // normals: 3 planes, features: C
  std::vector<Int> last;
  std::vector<S> w;
  ForwardScratch(int tile_size, int channels)
      : P(tile_size * tile_size),
        T(P + kMaxLanes),
        depth(P + kMaxLanes),
        median(P + kMaxLanes),
        done(P + kMaxLanes),
        normals(static_cast<size_t>(3) * P + kMaxLanes),
        features(static_cast<size_t>(channels) * P + kMaxLanes),
        last(P + kMaxLanes),
        w(tile_size + kMaxLanes) {}
};

template <class P, typename S = typename P::S>
DAMA_LANES_INLINE void forward_tile(const ProjectedSplat<S>* projected, const S* features,
                                    int channels, const TileGrid& grid, const int32_t* tile_offset,
                                    const int32_t* tile_splats, const ForwardOutputs<S>& out,
                                    int64_t tile, ForwardScratch<S>& st) {
  using V = typename P::V;
  using M = typename P::M;
  constexpr int W = P::kLanes;
  const TileBounds b = tile_bounds(grid, tile);
  const int ts = grid.tile_size;
  const int NP = st.P;
  const int C = channels;
  std::fill(st.T.begin(), st.T.end(), S(1));
  std::fill(st.depth.begin(), st.depth.end(), S(0));
  std::fill(st.median.begin(), st.median.end(), S(0));
  std::fill(st.normals.begin(), st.normals.end(), S(0));
  std::fill(st.features.begin(), st.features.end(), S(0));
  std::fill(st.last.begin(), st.last.end(), 0);
  int active = 0;
  for (int rl = 0; rl < ts; ++rl) {
    for (int cl = 0; cl < ts; ++cl) {
      const bool inside = b.x0 + cl <= b.x1 && b.y0 + rl <= b.y1;
      st.done[rl * ts + cl] = inside ? S(0) : S(1);  // pixels past the image edge never blend
      active += inside ? 1 : 0;
    }
  }

  const int32_t begin = tile_offset[tile];
  const int32_t end = tile_offset[tile + 1];
  int64_t evaluations = 0;
  const bool count_evaluations = out.tile_evaluations != nullptr;
  const V lanes = lane_index<P>();
  for (int32_t pos = begin; pos < end && active > 0; ++pos) {
    const int32_t id = tile_splats[pos];
    const ProjectedSplat<S>& s = projected[id];
    const int c0 = std::max<int>(s.rect[0], b.x0), c1 = std::min<int>(s.rect[2], b.x1);
    const int r0 = std::max<int>(s.rect[1], b.y0), r1 = std::min<int>(s.rect[3], b.y1);
    const int len = c1 - c0 + 1;
    const S* f = features + static_cast<int64_t>(id) * C;
    const M contributor = M{} + static_cast<typename P::Int>(pos - begin + 1);
    for (int r = r0; r <= r1; ++r) {
      const RowSetup<S> row = make_row_setup(s, S(r) + S(0.5));
      const int o = (r - b.y0) * ts + (c0 - b.x0);
      int stops = 0;
      for (int j0 = 0; j0 < len; j0 += W) {
        const int q = o + j0;
        const LanePack<P> e = eval_lanes<P>(s, row, column_offsets<P>(s, c0 + j0));
        const M in_rect = (lanes + S(j0)) < S(len);
        const V done = load<P>(&st.done[q]);
        const M live = in_rect & (e.alpha > S(0)) & (done == S(0));
        if (count_evaluations) evaluations += count_lanes<P>(in_rect & (done == S(0)));
        const V t = load<P>(&st.T[q]);
        const V next = t * (S(1) - e.alpha);
        const M stop = live & (next < S(kMinTransmittance));
        const M blend = live & ~stop;
        const V w = blend ? e.alpha * t : V{};
        store<P>(&st.w[j0], w);
        store<P>(&st.depth[q], load<P>(&st.depth[q]) + w * e.z);
        for (int k = 0; k < 3; ++k) {
          S* n = &st.normals[static_cast<size_t>(k) * NP + q];
          store<P>(n, load<P>(n) + w * s.normal[k]);
        }
        store<P>(&st.median[q],
                 (blend & (t > S(kMedianTransmittance))) ? e.z : load<P>(&st.median[q]));
        store<P>(&st.T[q], blend ? next : t);
        store_int<P>(&st.last[q], blend ? contributor : load_int<P>(&st.last[q]));
        store<P>(&st.done[q], stop ? broadcast<P>(S(1)) : done);
        stops += count_lanes<P>(stop);
      }
      for (int k = 0; k < C; ++k) {
        S* F = &st.features[static_cast<size_t>(k) * NP + o];
        const S fk = f[k];
        for (int j0 = 0; j0 < len; j0 += W)
          store<P>(&F[j0], load<P>(&F[j0]) + load<P>(&st.w[j0]) * fk);
      }
      active -= stops;
    }
  }

  for (int r = b.y0; r <= b.y1; ++r) {
    for (int c = b.x0; c <= b.x1; ++c) {
      const int p = (r - b.y0) * ts + (c - b.x0);
      const int64_t g = static_cast<int64_t>(r) * grid.width + c;
      for (int k = 0; k < C; ++k) {
        out.features[g * C + k] = st.features[static_cast<size_t>(k) * NP + p];
      }
      for (int k = 0; k < 3; ++k)
        out.normals[g * 3 + k] = st.normals[static_cast<size_t>(k) * NP + p];
      out.alpha[g] = S(1) - st.T[p];
      out.final_T[g] = st.T[p];
      out.depth_sum[g] = st.depth[p];
      out.median[g] = st.median[p];
      out.last[g] = static_cast<int32_t>(st.last[p]);
    }
  }
  if (out.tile_evaluations) out.tile_evaluations[tile] = evaluations;
}

// Per-thread state of the backward pass: per-pixel running state and cotangents (structure of
// arrays, row stride tile_size, padded by one pack), per-lane buffers and per-lane gradient
// partial sums (Slot::size(C) planes of `stride` lanes).
template <typename S>
struct BackwardScratch {
  using Int = typename Pack<S, 16>::Int;
  int P, G, stride;
  std::vector<S> T, s_dot, final_T, g_alpha, g_depth, g_normals, g_features;
  std::vector<Int> last;
  std::vector<S> w;
  std::vector<S> acc;
  BackwardScratch(int tile_size, int channels)
      : P(tile_size * tile_size),
        G(Slot::size(channels)),
        stride(tile_size + kMaxLanes),
        T(P + kMaxLanes),
        s_dot(P + kMaxLanes),
        final_T(P + kMaxLanes),
        g_alpha(P + kMaxLanes),
        g_depth(P + kMaxLanes),
        g_normals(static_cast<size_t>(3) * P + kMaxLanes),
        g_features(static_cast<size_t>(channels) * P + kMaxLanes),
        last(P + kMaxLanes),
        w(stride),
        acc(static_cast<size_t>(G) * stride) {}
};

template <class P, typename S = typename P::S>
DAMA_LANES_INLINE void backward_tile(const ProjectedSplat<S>* projected, const S* features,
                                     int channels, const TileGrid& grid, const int32_t* tile_offset,
                                     const int32_t* tile_splats, const int32_t* tile_entry,
                                     const S* final_T, const int32_t* last,
                                     const PixelCotangents<S>& cot, S* slots, int64_t tile,
                                     BackwardScratch<S>& st) {
  using V = typename P::V;
  using M = typename P::M;
  using Int = typename P::Int;
  constexpr int W = P::kLanes;
  const TileBounds b = tile_bounds(grid, tile);
  const int ts = grid.tile_size;
  const int NP = st.P;
  const int C = channels;
  const int G = st.G;
  const int stride = st.stride;
  std::fill(st.last.begin(), st.last.end(), 0);  // pixels past the image edge have no contributor
  int max_last = 0;
  for (int r = b.y0; r <= b.y1; ++r) {
    for (int c = b.x0; c <= b.x1; ++c) {
      const int p = (r - b.y0) * ts + (c - b.x0);
      const int64_t g = static_cast<int64_t>(r) * grid.width + c;
      st.T[p] = final_T[g];
      st.final_T[p] = final_T[g];
      st.s_dot[p] = S(0);
      st.last[p] = last[g];
      st.g_alpha[p] = cot.alpha[g];
      st.g_depth[p] = cot.depth_sum[g];
      for (int k = 0; k < 3; ++k) {
        st.g_normals[static_cast<size_t>(k) * NP + p] = cot.normals[3 * g + k];
      }
      for (int k = 0; k < C; ++k) {
        st.g_features[static_cast<size_t>(k) * NP + p] = cot.features[g * C + k];
      }
      max_last = std::max(max_last, last[g]);
    }
  }
  const int32_t begin = tile_offset[tile];
  const int32_t end = tile_offset[tile + 1];
  // Splats behind every pixel's last contributor receive nothing.
  for (int64_t e = static_cast<int64_t>(begin) + max_last; e < end; ++e) {
    std::fill_n(slots + static_cast<int64_t>(tile_entry[e]) * G, G, S(0));
  }

  const V lanes = lane_index<P>();
  for (int k = max_last - 1; k >= 0; --k) {
    const int32_t pos = begin + k;
    const int32_t id = tile_splats[pos];
    const ProjectedSplat<S>& s = projected[id];
    const int c0 = std::max<int>(s.rect[0], b.x0), c1 = std::min<int>(s.rect[2], b.x1);
    const int r0 = std::max<int>(s.rect[1], b.y0), r1 = std::min<int>(s.rect[3], b.y1);
    const int len = c1 - c0 + 1;
    const S* f = features + static_cast<int64_t>(id) * C;
    S* acc = st.acc.data();
    const int used_lanes = (len + W - 1) / W * W;
    for (int m = 0; m < G; ++m) std::fill_n(acc + m * stride, used_lanes, S(0));
    const M position = M{} + static_cast<Int>(k);

    for (int r = r0; r <= r1; ++r) {
      const RowSetup<S> row = make_row_setup(s, S(r) + S(0.5));
      const int o = (r - b.y0) * ts + (c0 - b.x0);
      for (int j0 = 0; j0 < len; j0 += W) {
        const int q = o + j0;
        const V dx = column_offsets<P>(s, c0 + j0);
        const LanePack<P> e = eval_lanes<P>(s, row, dx);
        const M valid =
            ((lanes + S(j0)) < S(len)) & (e.alpha > S(0)) & (position < load_int<P>(&st.last[q]));
        const V a = valid ? e.alpha : V{};
        // ∂L/∂(this splat's colour, depth and normal) · (c, z, n) at these pixels.
        V qv = load<P>(&st.g_depth[q]) * e.z;
        for (int m = 0; m < 3; ++m)
          qv += load<P>(&st.g_normals[static_cast<size_t>(m) * NP + q]) * s.normal[m];
        for (int c = 0; c < C; ++c)
          qv += load<P>(&st.g_features[static_cast<size_t>(c) * NP + q]) * f[c];
        // Un-blend: T in front of this splat, then ∂L/∂α.
        const V inv_one_minus = S(1) / (S(1) - a);  // 1 − α ≥ 0.01
        const V t = load<P>(&st.T[q]) * inv_one_minus;
        const V w = a * t;
        const V sd = load<P>(&st.s_dot[q]);
        const V dalpha =
            t * qv - (sd - load<P>(&st.g_alpha[q]) * load<P>(&st.final_T[q])) * inv_one_minus;
        store<P>(&st.s_dot[q], valid ? sd + w * qv : sd);
        store<P>(&st.T[q], t);
        store<P>(&st.w[j0], w);
        const M gate = valid & ~e.clamped;
        const V dL_dG = gate ? s.opacity * dalpha : V{};
        S* acc_j = acc + j0;
        auto add = [&](int plane, const V& value) {
          S* p = acc_j + plane * stride;
          store<P>(p, load<P>(p) + value);
        };
        add(Slot::kOpacity, gate ? e.G * dalpha : V{});
        for (int m = 0; m < 3; ++m) {
          add(Slot::kNormal + m, w * load<P>(&st.g_normals[static_cast<size_t>(m) * NP + q]));
        }
        accumulate_geometry_vjp<P>(s, row, dx, e, valid, dL_dG, w * load<P>(&st.g_depth[q]), acc_j,
                                   stride);
      }
      for (int c = 0; c < C; ++c) {
        const S* gF = &st.g_features[static_cast<size_t>(c) * NP + o];
        S* af = acc + (Slot::kFeatures + c) * stride;
        for (int j0 = 0; j0 < len; j0 += W) {
          store<P>(&af[j0], load<P>(&af[j0]) + load<P>(&st.w[j0]) * load<P>(&gF[j0]));
        }
      }
    }
    // Lane partial sums → this (tile, splat) slot, in a fixed order.
    S* slot = slots + static_cast<int64_t>(tile_entry[pos]) * G;
    for (int m = 0; m < G; ++m) {
      S sum = S(0);
      for (int j = 0; j < len; ++j) sum += acc[m * stride + j];
      slot[m] = sum;
    }
  }
}

// The tile kernels for each pack width; the AVX2 ones only run where the CPU has AVX2.
template <typename S>
void forward_tile_sse(const ProjectedSplat<S>* projected, const S* features, int channels,
                      const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                      const ForwardOutputs<S>& out, int64_t tile, ForwardScratch<S>& st) {
  forward_tile<Pack<S, 16>>(projected, features, channels, grid, tile_offset, tile_splats, out,
                            tile, st);
}
template <typename S>
void backward_tile_sse(const ProjectedSplat<S>* projected, const S* features, int channels,
                       const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                       const int32_t* tile_entry, const S* final_T, const int32_t* last,
                       const PixelCotangents<S>& cot, S* slots, int64_t tile,
                       BackwardScratch<S>& st) {
  backward_tile<Pack<S, 16>>(projected, features, channels, grid, tile_offset, tile_splats,
                             tile_entry, final_T, last, cot, slots, tile, st);
}
#if DAMA_HAVE_AVX2_PATH
template <typename S>
__attribute__((target("avx2"))) void forward_tile_avx2(
    const ProjectedSplat<S>* projected, const S* features, int channels, const TileGrid& grid,
    const int32_t* tile_offset, const int32_t* tile_splats, const ForwardOutputs<S>& out,
    int64_t tile, ForwardScratch<S>& st) {
  forward_tile<Pack<S, 32>>(projected, features, channels, grid, tile_offset, tile_splats, out,
                            tile, st);
}
template <typename S>
__attribute__((target("avx2"))) void backward_tile_avx2(
    const ProjectedSplat<S>* projected, const S* features, int channels, const TileGrid& grid,
    const int32_t* tile_offset, const int32_t* tile_splats, const int32_t* tile_entry,
    const S* final_T, const int32_t* last, const PixelCotangents<S>& cot, S* slots, int64_t tile,
    BackwardScratch<S>& st) {
  backward_tile<Pack<S, 32>>(projected, features, channels, grid, tile_offset, tile_splats,
                             tile_entry, final_T, last, cot, slots, tile, st);
}
#endif

std::atomic<int> g_max_pack_bytes{32};

bool cpu_has_avx2() {
#if DAMA_HAVE_AVX2_PATH
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
#else
  return false;
#endif
}

}  // namespace

void set_max_pack_bytes(int bytes) {
  g_max_pack_bytes = bytes;
}

int pack_bytes() {
  return g_max_pack_bytes >= 32 && cpu_has_avx2() ? 32 : 16;
}

TileGrid make_tile_grid(int width, int height, int tile_size) {
  TileGrid g;
  g.tile_size = tile_size;
  g.width = width;
  g.height = height;
  g.tiles_x = (width + tile_size - 1) / tile_size;
  g.tiles_y = (height + tile_size - 1) / tile_size;
  return g;
}

template <typename S>
void project(const SplatInputs<S>& in, const CameraParams& cam, ProjectedSplat<S>* projected,
             uint8_t* visible) {
  parallel_for(0, in.count, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      double mean[3], quat[4], scale[2];
      for (int k = 0; k < 3; ++k) mean[k] = in.means[3 * i + k];
      for (int k = 0; k < 4; ++k) quat[k] = in.quats[4 * i + k];
      for (int k = 0; k < 2; ++k) scale[k] = in.scales[2 * i + k];
      SplatGeometry g;
      visible[i] = splat_geometry(mean, quat, scale, cam, &g) &&
                   project_splat(g, drawn_opacity(g, in.opacities[i], cam), cam, &projected[i]);
    }
  });
}

template <typename S>
int64_t sort_and_count(const ProjectedSplat<S>* projected, const uint8_t* visible, int64_t n,
                       const TileGrid& grid, int32_t* order, int32_t* entry_base,
                       int64_t* entries_out) {
  std::vector<uint32_t> keys;
  std::vector<int32_t> ids;
  for (int64_t i = 0; i < n; ++i) {
    if (!visible[i]) continue;
    keys.push_back(depth_key(projected[i].depth));
    ids.push_back(static_cast<int32_t>(i));
  }
  radix_sort(keys, ids);
  const int64_t count = static_cast<int64_t>(ids.size());
  int64_t entries = 0;
  for (int64_t k = 0; k < count; ++k) {
    order[k] = ids[k];
    entry_base[k] = static_cast<int32_t>(entries);
    int tx0, ty0, tx1, ty1;
    tile_rect(projected[ids[k]], grid, &tx0, &ty0, &tx1, &ty1);
    entries += static_cast<int64_t>(tx1 - tx0 + 1) * (ty1 - ty0 + 1);
  }
  entry_base[count] = static_cast<int32_t>(entries);
  *entries_out = entries;
  return count;
}

template <typename S>
void fill_tiles(const ProjectedSplat<S>* projected, const int32_t* order, const int32_t* entry_base,
                int64_t visible_count, const TileGrid& grid, int32_t* tile_offset,
                int32_t* tile_splats, int32_t* tile_entry) {
  const int64_t tiles = grid.count();
  std::vector<int32_t> cursor(tiles + 1, 0);
  for (int64_t k = 0; k < visible_count; ++k) {
    int tx0, ty0, tx1, ty1;
    tile_rect(projected[order[k]], grid, &tx0, &ty0, &tx1, &ty1);
    for (int ty = ty0; ty <= ty1; ++ty) {
      for (int tx = tx0; tx <= tx1; ++tx) ++cursor[static_cast<int64_t>(ty) * grid.tiles_x + tx];
    }
  }
  int32_t sum = 0;
  for (int64_t t = 0; t < tiles; ++t) {
    tile_offset[t] = sum;
    sum += cursor[t];
    cursor[t] = tile_offset[t];
  }
  tile_offset[tiles] = sum;
  for (int64_t k = 0; k < visible_count; ++k) {
    const int32_t id = order[k];
    int tx0, ty0, tx1, ty1;
    tile_rect(projected[id], grid, &tx0, &ty0, &tx1, &ty1);
    int32_t e = entry_base[k];
    for (int ty = ty0; ty <= ty1; ++ty) {
      for (int tx = tx0; tx <= tx1; ++tx) {
        const int32_t pos = cursor[static_cast<int64_t>(ty) * grid.tiles_x + tx]++;
        tile_splats[pos] = id;
        tile_entry[pos] = e++;
      }
    }
  }
}

template <typename S>
void forward(const ProjectedSplat<S>* projected, const S* features, int channels,
             const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
             const ForwardOutputs<S>& out) {
  auto* kernel = &forward_tile_sse<S>;
#if DAMA_HAVE_AVX2_PATH
  if (pack_bytes() == 32) kernel = &forward_tile_avx2<S>;
#endif
  parallel_dynamic(
      grid.count(), [&] { return ForwardScratch<S>(grid.tile_size, channels); },
      [&](ForwardScratch<S>& st, int64_t tile) {
        kernel(projected, features, channels, grid, tile_offset, tile_splats, out, tile, st);
      });
}

template <typename S>
void backward_tiles(const ProjectedSplat<S>* projected, const S* features, int channels,
                    const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                    const int32_t* tile_entry, const S* final_T, const int32_t* last,
                    const PixelCotangents<S>& cot, S* slots) {
  auto* kernel = &backward_tile_sse<S>;
#if DAMA_HAVE_AVX2_PATH
  if (pack_bytes() == 32) kernel = &backward_tile_avx2<S>;
#endif
  parallel_dynamic(
      grid.count(), [&] { return BackwardScratch<S>(grid.tile_size, channels); },
      [&](BackwardScratch<S>& st, int64_t tile) {
        kernel(projected, features, channels, grid, tile_offset, tile_splats, tile_entry, final_T,
               last, cot, slots, tile, st);
      });
}

template <typename S>
void backward_splats(const SplatInputs<S>& in, const CameraParams& cam,
                     const ProjectedSplat<S>* projected, const int32_t* order,
                     const int32_t* entry_base, int64_t visible_count, const S* slots,
                     const SplatGradients<S>& grads) {
  const int C = in.channels;
  const size_t G = static_cast<size_t>(Slot::size(C));
  parallel_for(0, visible_count, 512, [&](int64_t begin, int64_t end) {
    std::vector<double> sum(G);
    for (int64_t k = begin; k < end; ++k) {
      const int32_t id = order[k];
      std::fill(sum.begin(), sum.end(), 0.0);
      for (int32_t e = entry_base[k]; e < entry_base[k + 1]; ++e) {
        const S* slot = slots + static_cast<int64_t>(e) * G;
        for (size_t j = 0; j < G; ++j) sum[j] += slot[j];
      }
      double mean[3], quat[4], scale[2];
      for (int j = 0; j < 3; ++j) mean[j] = in.means[3 * id + j];
      for (int j = 0; j < 4; ++j) quat[j] = in.quats[4 * id + j];
      for (int j = 0; j < 2; ++j) scale[j] = in.scales[2 * id + j];
      SplatGeometry g;
      splat_geometry(mean, quat, scale, cam, &g);  // visible, so it succeeds as in the forward
      const double centre[2] = {static_cast<double>(projected[id].centre[0]),
                                static_cast<double>(projected[id].centre[1])};
      SplatGrads out;
      splat_vjp(g, scale, in.opacities[id], centre, sum.data(), cam, &out);
      for (int j = 0; j < 3; ++j) grads.means[3 * id + j] = static_cast<S>(out.mean[j]);
      for (int j = 0; j < 4; ++j) grads.quats[4 * id + j] = static_cast<S>(out.quat[j]);
      for (int j = 0; j < 2; ++j) grads.scales[2 * id + j] = static_cast<S>(out.scale[j]);
      grads.opacities[id] = static_cast<S>(out.opacity);
      for (int j = 0; j < C; ++j) {
        grads.features[static_cast<int64_t>(id) * C + j] = static_cast<S>(sum[Slot::kFeatures + j]);
      }
    }
  });
}

#define DAMA_INSTANTIATE(S)                                                                      \
  template void project<S>(const SplatInputs<S>&, const CameraParams&, ProjectedSplat<S>*,       \
                           uint8_t*);                                                            \
  template int64_t sort_and_count<S>(const ProjectedSplat<S>*, const uint8_t*, int64_t,          \
                                     const TileGrid&, int32_t*, int32_t*, int64_t*);             \
  template void fill_tiles<S>(const ProjectedSplat<S>*, const int32_t*, const int32_t*, int64_t, \
                              const TileGrid&, int32_t*, int32_t*, int32_t*);                    \
  template void forward<S>(const ProjectedSplat<S>*, const S*, int, const TileGrid&,             \
                           const int32_t*, const int32_t*, const ForwardOutputs<S>&);            \
  template void backward_tiles<S>(const ProjectedSplat<S>*, const S*, int, const TileGrid&,      \
                                  const int32_t*, const int32_t*, const int32_t*, const S*,      \
                                  const int32_t*, const PixelCotangents<S>&, S*);                \
  template void backward_splats<S>(const SplatInputs<S>&, const CameraParams&,                   \
                                   const ProjectedSplat<S>*, const int32_t*, const int32_t*,     \
                                   int64_t, const S*, const SplatGradients<S>&);

DAMA_INSTANTIATE(float)
DAMA_INSTANTIATE(double)
#undef DAMA_INSTANTIATE

}  // namespace dama::render::cpu

#include "dama/render/cpu/raster_cpu.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <vector>

namespace dama::render::cpu {
namespace {

// Runs task(i) for i in [0, count) on all intra-op threads, handing out indices dynamically (tiles
// differ a lot in cost). `make_worker` builds one per-thread state; task(state, i).
template <typename MakeWorker, typename Task>
void parallel_dynamic(int64_t count, const MakeWorker& make_worker, const Task& task) {
  if (count <= 0) return;
  const int64_t threads = std::min<int64_t>(at::get_num_threads(), count);
  std::atomic<int64_t> next{0};
  at::parallel_for(0, threads, 1, [&](int64_t begin, int64_t end) {
    for (int64_t w = begin; w < end; ++w) {
      auto worker = make_worker();
      for (int64_t i = next.fetch_add(1); i < count; i = next.fetch_add(1)) task(worker, i);
    }
  });
}

struct TileBounds {
  int x0, y0, x1, y1;  // inclusive pixel bounds
  int width() const { return x1 - x0 + 1; }
  int pixels() const { return (x1 - x0 + 1) * (y1 - y0 + 1); }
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

// Per-thread state of the forward pass: one tile's pixel accumulators.
template <typename S>
struct ForwardScratch {
  std::vector<S> T, features, depth, normals, median;
  std::vector<int32_t> last;
  std::vector<uint8_t> done;
  ForwardScratch(int pixels, int channels)
      : T(pixels),
        features(static_cast<size_t>(pixels) * channels),
        depth(pixels),
        normals(static_cast<size_t>(pixels) * 3),
        median(pixels),
        last(pixels),
        done(pixels) {}
  void reset() {
    std::fill(T.begin(), T.end(), S(1));
    std::fill(features.begin(), features.end(), S(0));
    std::fill(depth.begin(), depth.end(), S(0));
    std::fill(normals.begin(), normals.end(), S(0));
    std::fill(median.begin(), median.end(), S(0));
    std::fill(last.begin(), last.end(), 0);
    std::fill(done.begin(), done.end(), uint8_t(0));
  }
};

template <typename S>
void forward_tile(const ProjectedSplat<S>* projected, const S* features, int channels,
                  const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                  const ForwardOutputs<S>& out, int64_t tile, ForwardScratch<S>& st) {
  const TileBounds b = tile_bounds(grid, tile);
  const int tw = b.width();
  const int npix = b.pixels();
  const int C = channels;
  st.reset();

  const int32_t begin = tile_offset[tile];
  const int32_t end = tile_offset[tile + 1];
  int active = npix;
  for (int32_t pos = begin; pos < end && active > 0; ++pos) {
    const int32_t id = tile_splats[pos];
    const ProjectedSplat<S>& s = projected[id];
    const int c0 = std::max<int>(s.rect[0], b.x0), c1 = std::min<int>(s.rect[2], b.x1);
    const int r0 = std::max<int>(s.rect[1], b.y0), r1 = std::min<int>(s.rect[3], b.y1);
    const S* f = features + static_cast<int64_t>(id) * C;
    for (int r = r0; r <= r1; ++r) {
      const S py = S(r) + S(0.5);
      for (int c = c0; c <= c1; ++c) {
        const int p = (r - b.y0) * tw + (c - b.x0);
        if (st.done[p]) continue;
        Hit<S> h;
        if (!evaluate(s, S(c) + S(0.5), py, &h)) continue;
        const S T = st.T[p];
        const S next = T * (S(1) - h.alpha);
        if (next < S(kMinTransmittance)) {
          st.done[p] = 1;
          --active;
          continue;
        }
        const S w = h.alpha * T;
        S* acc = &st.features[static_cast<size_t>(p) * C];
        for (int k = 0; k < C; ++k) acc[k] += w * f[k];
        st.depth[p] += w * h.z;
        for (int k = 0; k < 3; ++k) st.normals[3 * p + k] += w * s.normal[k];
        if (T > S(kMedianTransmittance)) st.median[p] = h.z;
        st.T[p] = next;
        st.last[p] = pos - begin + 1;
      }
    }
  }

  for (int r = b.y0; r <= b.y1; ++r) {
    for (int c = b.x0; c <= b.x1; ++c) {
      const int p = (r - b.y0) * tw + (c - b.x0);
      const int64_t g = static_cast<int64_t>(r) * grid.width + c;
      std::copy_n(&st.features[static_cast<size_t>(p) * C], C, out.features + g * C);
      std::copy_n(&st.normals[3 * static_cast<size_t>(p)], 3, out.normals + g * 3);
      out.alpha[g] = S(1) - st.T[p];
      out.final_T[g] = st.T[p];
      out.depth_sum[g] = st.depth[p];
      out.median[g] = st.median[p];
      out.last[g] = st.last[p];
    }
  }
}

// Per-thread state of the backward pass.
template <typename S>
struct BackwardScratch {
  std::vector<S> T, s_dot;
  std::vector<int32_t> last;
  explicit BackwardScratch(int pixels) : T(pixels), s_dot(pixels), last(pixels) {}
};

template <typename S>
void backward_tile(const ProjectedSplat<S>* projected, const S* features, int channels,
                   const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                   const S* final_T, const int32_t* last, const PixelCotangents<S>& cot, S* slots,
                   int64_t tile, BackwardScratch<S>& st) {
  const TileBounds b = tile_bounds(grid, tile);
  const int tw = b.width();
  const int C = channels;
  const int G = Slot::size(C);
  int max_last = 0;
  for (int r = b.y0; r <= b.y1; ++r) {
    for (int c = b.x0; c <= b.x1; ++c) {
      const int p = (r - b.y0) * tw + (c - b.x0);
      const int64_t g = static_cast<int64_t>(r) * grid.width + c;
      st.T[p] = final_T[g];
      st.s_dot[p] = S(0);
      st.last[p] = last[g];
      max_last = std::max(max_last, last[g]);
    }
  }
  const int32_t begin = tile_offset[tile];
  const int32_t end = tile_offset[tile + 1];
  // Splats behind every pixel's last contributor receive nothing.
  for (int64_t e = static_cast<int64_t>(begin) + max_last; e < end; ++e) {
    std::fill_n(slots + e * G, G, S(0));
  }

  for (int k = max_last - 1; k >= 0; --k) {
    const int32_t pos = begin + k;
    const int32_t id = tile_splats[pos];
    const ProjectedSplat<S>& s = projected[id];
    S* slot = slots + static_cast<int64_t>(pos) * G;
    std::fill_n(slot, G, S(0));
    const int c0 = std::max<int>(s.rect[0], b.x0), c1 = std::min<int>(s.rect[2], b.x1);
    const int r0 = std::max<int>(s.rect[1], b.y0), r1 = std::min<int>(s.rect[3], b.y1);
    const S* f = features + static_cast<int64_t>(id) * C;
    for (int r = r0; r <= r1; ++r) {
      const S py = S(r) + S(0.5);
      for (int c = c0; c <= c1; ++c) {
        const int p = (r - b.y0) * tw + (c - b.x0);
        if (k >= st.last[p]) continue;
        Hit<S> h;
        if (!evaluate(s, S(c) + S(0.5), py, &h)) continue;
        const int64_t g = static_cast<int64_t>(r) * grid.width + c;
        const S one_minus = S(1) - h.alpha;
        const S T = st.T[p] / one_minus;  // transmittance in front of this splat
        const S w = h.alpha * T;
        const S* gF = cot.features + g * C;
        const S* gN = cot.normals + g * 3;
        const S gD = cot.depth_sum[g];
        S q = gD * h.z + gN[0] * s.normal[0] + gN[1] * s.normal[1] + gN[2] * s.normal[2];
        for (int ch = 0; ch < C; ++ch) q += gF[ch] * f[ch];
        const S dalpha = T * q - (st.s_dot[p] - cot.alpha[g] * final_T[g]) / one_minus;
        st.s_dot[p] += w * q;
        st.T[p] = T;
        for (int ch = 0; ch < C; ++ch) slot[Slot::kFeatures + ch] += w * gF[ch];
        for (int j = 0; j < 3; ++j) slot[Slot::kNormal + j] += w * gN[j];
        S dL_dG = S(0);
        if (!h.clamped) {
          dL_dG = s.opacity * dalpha;
          slot[Slot::kOpacity] += h.G * dalpha;
        }
        accumulate_hit_vjp(s, h, dL_dG, w * gD, slot);
      }
    }
  }
}

}  // namespace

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
  at::parallel_for(0, in.count, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      double mean[3], quat[4], scale[2];
      for (int k = 0; k < 3; ++k) mean[k] = in.means[3 * i + k];
      for (int k = 0; k < 4; ++k) quat[k] = in.quats[4 * i + k];
      for (int k = 0; k < 2; ++k) scale[k] = in.scales[2 * i + k];
      SplatGeometry g;
      visible[i] = splat_geometry(mean, quat, scale, cam, &g) &&
                   project_splat(g, static_cast<double>(in.opacities[i]), cam, &projected[i]);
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
                int32_t* tile_splats, int32_t* entry_slot) {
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
        entry_slot[e++] = pos;
      }
    }
  }
}

template <typename S>
void forward(const ProjectedSplat<S>* projected, const S* features, int channels,
             const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
             const ForwardOutputs<S>& out) {
  const int pixels = grid.tile_size * grid.tile_size;
  parallel_dynamic(
      grid.count(), [&] { return ForwardScratch<S>(pixels, channels); },
      [&](ForwardScratch<S>& st, int64_t tile) {
        forward_tile(projected, features, channels, grid, tile_offset, tile_splats, out, tile, st);
      });
}

template <typename S>
void backward_tiles(const ProjectedSplat<S>* projected, const S* features, int channels,
                    const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                    const S* final_T, const int32_t* last, const PixelCotangents<S>& cot,
                    S* slots) {
  const int pixels = grid.tile_size * grid.tile_size;
  parallel_dynamic(
      grid.count(), [&] { return BackwardScratch<S>(pixels); },
      [&](BackwardScratch<S>& st, int64_t tile) {
        backward_tile(projected, features, channels, grid, tile_offset, tile_splats, final_T, last,
                      cot, slots, tile, st);
      });
}

template <typename S>
void backward_splats(const SplatInputs<S>& in, const CameraParams& cam,
                     const ProjectedSplat<S>* projected, const int32_t* order,
                     const int32_t* entry_base, int64_t visible_count, const int32_t* entry_slot,
                     const S* slots, const SplatGradients<S>& grads) {
  const int C = in.channels;
  const size_t G = static_cast<size_t>(Slot::size(C));
  at::parallel_for(0, visible_count, 512, [&](int64_t begin, int64_t end) {
    std::vector<double> sum(G);
    for (int64_t k = begin; k < end; ++k) {
      const int32_t id = order[k];
      std::fill(sum.begin(), sum.end(), 0.0);
      for (int32_t e = entry_base[k]; e < entry_base[k + 1]; ++e) {
        const S* slot = slots + static_cast<int64_t>(entry_slot[e]) * G;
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
      splat_vjp(g, scale, centre, sum.data(), cam, &out);
      for (int j = 0; j < 3; ++j) grads.means[3 * id + j] = static_cast<S>(out.mean[j]);
      for (int j = 0; j < 4; ++j) grads.quats[4 * id + j] = static_cast<S>(out.quat[j]);
      for (int j = 0; j < 2; ++j) grads.scales[2 * id + j] = static_cast<S>(out.scale[j]);
      grads.opacities[id] = static_cast<S>(sum[Slot::kOpacity]);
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
                                  const int32_t*, const int32_t*, const S*, const int32_t*,      \
                                  const PixelCotangents<S>&, S*);                                \
  template void backward_splats<S>(const SplatInputs<S>&, const CameraParams&,                   \
                                   const ProjectedSplat<S>*, const int32_t*, const int32_t*,     \
                                   int64_t, const int32_t*, const S*, const SplatGradients<S>&);

DAMA_INSTANTIATE(float)
DAMA_INSTANTIATE(double)
#undef DAMA_INSTANTIATE

}  // namespace dama::render::cpu

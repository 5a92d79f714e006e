#pragma once
// CPU backend of the 2DGS surfel rasterizer: projection, tile binning, forward and backward passes
// on caller-owned raw buffers (the autograd boundary in render/rasterize.cpp owns the memory).
// S is float (production) or double (finite-difference tests); the per-splat projection and its VJP
// always run in double.
//
// Pipeline: project() → sort_and_count() → fill_tiles() → forward(); backward: backward_tiles() →
// backward_splats(). Every stage is deterministic: work is split over tiles or splats, each output
// element is written by one task, and per-(tile, splat) gradient partial sums are reduced per splat
// in a fixed order, so results are bit-identical for any thread count.
#include <cstdint>

#include "dama/render/cpu/splat_math.h"

namespace dama::render::cpu {

template <typename S>
struct SplatInputs {
  const S* means;      // (N,3)
  const S* quats;      // (N,4) (w, x, y, z), not necessarily unit
  const S* scales;     // (N,2)
  const S* opacities;  // (N)
  const S* features;   // (N,C)
  int64_t count;       // N
  int channels;        // C ≥ 1
};

struct TileGrid {
  int tile_size;
  int tiles_x;
  int tiles_y;
  int width;
  int height;
  int64_t count() const { return static_cast<int64_t>(tiles_x) * tiles_y; }
};

TileGrid make_tile_grid(int width, int height, int tile_size);

// Pixel-pack width of the tile kernels in bytes: 32 (AVX2) where the CPU has it, else 16. Every
// width gives bit-identical results; set_max_pack_bytes(16) forces the narrow one (tests).
int pack_bytes();
void set_max_pack_bytes(int bytes);

// Projects every splat; visible[i] = 1 when splat i can touch a pixel (then projected[i] is set).
template <typename S>
void project(const SplatInputs<S>& in, const CameraParams& cam, ProjectedSplat<S>* projected,
             uint8_t* visible);

// Visible splats sorted front to back by centre depth (ties by index) into order[0, V), and
// entry_base[k] = number of tiles covered by order[0, k) (entry_base has V + 1 values).
// order and entry_base need room for N and N + 1 values. Returns V; *entries = E, the total
// number of (tile, splat) pairs (entry_base is only valid when E fits in int32).
template <typename S>
int64_t sort_and_count(const ProjectedSplat<S>* projected, const uint8_t* visible, int64_t n,
                       const TileGrid& grid, int32_t* order, int32_t* entry_base, int64_t* entries);

// Per-tile front-to-back splat lists: tile t holds tile_splats[tile_offset[t], tile_offset[t+1]).
// tile_entry[pos] = the splat-major index of that (tile, splat) pair: entries of splat order[k]
// are entry_base[k] .. entry_base[k+1] − 1, its tiles in row-major order. tile_offset has
// grid.count() + 1 values; tile_splats and tile_entry E = entry_base[V].
template <typename S>
void fill_tiles(const ProjectedSplat<S>* projected, const int32_t* order, const int32_t* entry_base,
                int64_t visible_count, const TileGrid& grid, int32_t* tile_offset,
                int32_t* tile_splats, int32_t* tile_entry);

template <typename S>
struct ForwardOutputs {
  S* features;    // (H,W,C) Σ w c (no background)
  S* alpha;       // (H,W) 1 − T_final
  S* depth_sum;   // (H,W) Σ w z
  S* normals;     // (H,W,3) Σ w n
  S* median;      // (H,W) z of the last contributor with T > 0.5, else 0
  S* final_T;     // (H,W) saved for the backward
  int32_t* last;  // (H,W) 1 + position (in its tile list) of the last contributor, 0 if none
  int64_t* tile_evaluations = nullptr;  // optional (tiles): ray–splat evaluations per tile
};

template <typename S>
void forward(const ProjectedSplat<S>* projected, const S* features, int channels,
             const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
             const ForwardOutputs<S>& out);

template <typename S>
struct PixelCotangents {
  const S* features;   // (H,W,C)
  const S* alpha;      // (H,W)
  const S* depth_sum;  // (H,W)
  const S* normals;    // (H,W,3)
};

// Per-(tile, splat) partial sums of the VJP: slots has E × Slot::size(C) values, stored in
// splat-major entry order (slot tile_entry[pos] belongs to tile_splats[pos]). Every slot is
// written.
template <typename S>
void backward_tiles(const ProjectedSplat<S>* projected, const S* features, int channels,
                    const TileGrid& grid, const int32_t* tile_offset, const int32_t* tile_splats,
                    const int32_t* tile_entry, const S* final_T, const int32_t* last,
                    const PixelCotangents<S>& cot, S* slots);

template <typename S>
struct SplatGradients {
  S* means;      // (N,3)
  S* quats;      // (N,4)
  S* scales;     // (N,2)
  S* opacities;  // (N)
  S* features;   // (N,C)
};

// Sums each visible splat's slots in a fixed order and pushes them through the projection.
// Gradients of splats that are not visible are left untouched (the caller zero-fills).
template <typename S>
void backward_splats(const SplatInputs<S>& in, const CameraParams& cam,
                     const ProjectedSplat<S>* projected, const int32_t* order,
                     const int32_t* entry_base, int64_t visible_count, const S* slots,
                     const SplatGradients<S>& grads);

}  // namespace dama::render::cpu

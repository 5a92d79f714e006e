#pragma once
// Pieces shared by the stages: per-iteration randomness, splat assembly, the depth–normal loss.
#include <ATen/core/Tensor.h>

#include <cstdint>

#include "dama/core/rng.h"
#include "dama/model/anchored.h"
#include "dama/render/rasterize.h"

namespace dama::recon {

// Independent, reproducible randomness for iteration `it` of stage `stage` (so a resumed run
// draws exactly what an uninterrupted one would).
Rng iteration_rng(std::uint64_t seed, int stage, int it);

// Concatenates world geometries with their per-splat features (N_i, C) into one splat set.
render::Splats make_splats(const std::vector<model::GaussianGeometry>& parts,
                           const std::vector<at::Tensor>& features);

// The 2DGS depth–normal consistency loss of one render (L_n), weighted by its coverage.
at::Tensor depth_normal_loss(const render::RenderResult& render, const geometry::Camera& camera);

// n uniform values in [0,1): (n) float32 (random colours, random label vectors).
at::Tensor random_vector(Rng& rng, int n);

}  // namespace dama::recon

#pragma once
// Pieces shared by the stages: per-iteration randomness, splat assembly, the depth–normal loss.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "dama/core/rng.h"
#include "dama/model/anchored.h"
#include "dama/recon/optimisation.h"
#include "dama/recon/stages.h"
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

// The position parameter groups of `g` at the anchored rate `lr` (barycentric logits and
// offsets); free positions are metres, so they take a tenth of it — 3DGS's 1.6e-4 × the rig
// radius, since Adam moves every coordinate by about its rate on its first steps.
// `decay`: the rates fall exponentially to 1e-3 of themselves over the step.
std::vector<ParamGroup> position_groups(model::AnchoredGaussians& g, double lr,
                                        const std::string& prefix = "", bool decay = true);

// (name, tensor) of each group, for the finished-stage checkpoints.
std::vector<std::pair<std::string, at::Tensor*>> named_tensors(
    const std::vector<ParamGroup>& groups);
// Replaces every group's tensor by its detached value on the CPU (a stage is over).
void detach_to_cpu(const std::vector<ParamGroup>& groups);

// n uniform values in [0,1): (n) float32 on `device` (random colours, random label vectors).
at::Tensor random_vector(Rng& rng, int n, at::Device device = at::kCPU);

// A training view drawn uniformly by `rng`, on ctx.loop.device.
const View& draw_training_view(const StageContext& ctx, Rng& rng);

// What iterations [start, end) of the loop `stage` draw from iteration_rng(ctx.seed, stage, it):
// draw_training_view, then random_vector of n values (a background colour, label values). The
// values of all the iterations come as one tensor on the loops' device, made with one copy: a
// copy per step would wait for the device's queue at every step.
struct LoopDraws {
  int start = 0;
  std::vector<const View*> views;  // one per iteration
  at::Tensor values;               // (end − start, n) float32
  const View& view(int it) const { return *views[it - start]; }
  at::Tensor values_at(int it) const { return values[it - start]; }  // (n)
};
LoopDraws draw_iterations(const StageContext& ctx, int stage, int start, int end, int n);

}  // namespace dama::recon

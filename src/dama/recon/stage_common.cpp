#include "dama/recon/stage_common.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <vector>

#include "dama/core/error.h"
#include "dama/losses/depth_normal.h"

namespace dama::recon {

Rng iteration_rng(std::uint64_t seed, int stage, int it) {
  return Rng(seed).derive(static_cast<std::uint64_t>(stage) << 32 | static_cast<std::uint32_t>(it));
}

render::Splats make_splats(const std::vector<model::GaussianGeometry>& parts,
                           const std::vector<at::Tensor>& features) {
  std::vector<at::Tensor> m, q, s, o;
  for (const auto& p : parts) {
    m.push_back(p.means);
    q.push_back(p.quats);
    s.push_back(p.scales);
    o.push_back(p.opacities);
  }
  return {at::cat(m), at::cat(q), at::cat(s), at::cat(o), at::cat(features)};
}

at::Tensor depth_normal_loss(const render::RenderResult& render, const geometry::Camera& camera) {
  return losses::depth_normal_loss(render.normals, render.depth, camera, render.alpha.detach());
}

std::vector<ParamGroup> position_groups(model::AnchoredGaussians& g, double lr,
                                        const std::string& prefix, bool decay) {
  if (g.mean_param == model::MeanParam::kFree)
    return {{prefix + "local_xyz", &g.local_xyz, 0.1 * lr, decay}};
  return {{prefix + "bary_logits", &g.bary_logits, lr, decay},
          {prefix + "offset_raw", &g.offset_raw, lr, decay}};
}

std::vector<std::pair<std::string, at::Tensor*>> named_tensors(
    const std::vector<ParamGroup>& groups) {
  std::vector<std::pair<std::string, at::Tensor*>> out;
  for (const auto& g : groups) out.emplace_back(g.name, g.tensor);
  return out;
}

void detach_to_cpu(const std::vector<ParamGroup>& groups) {
  for (const auto& g : groups) *g.tensor = g.tensor->detach().cpu();
}

at::Tensor random_vector(Rng& rng, int n, at::Device device) {
  std::vector<float> v(n);
  for (auto& x : v) x = static_cast<float>(rng.uniform());
  return at::tensor(v).to(device);
}

void place_loops_on(StageContext& ctx, at::Device device) {
  LoopInputs& loop = ctx.loop;
  loop.device = device;
  loop.train.clear();
  for (const View& v : ctx.data->train) loop.train.push_back(to_device(v, device));
  loop.posed = model::to_device(ctx.posed.surface, device);
  loop.canonical = model::to_device(ctx.canonical.surface, device);
  loop.face_half_extents = ctx.posed.face_half_extents.to(device);
}

const View& draw_training_view(const StageContext& ctx, Rng& rng) {
  require(!ctx.loop.train.empty(), "StageContext", "place_loops_on was not called");
  return ctx.loop.train[rng.integer(0, static_cast<std::int64_t>(ctx.loop.train.size()) - 1)];
}

LoopDraws draw_iterations(const StageContext& ctx, int stage, int start, int end, int n) {
  LoopDraws d;
  d.start = start;
  const int count = std::max(0, end - start);
  std::vector<float> values;
  values.reserve(static_cast<std::size_t>(count) * n);
  for (int it = start; it < end; ++it) {
    Rng rng = iteration_rng(ctx.seed, stage, it);
    d.views.push_back(&draw_training_view(ctx, rng));
    for (int k = 0; k < n; ++k) values.push_back(static_cast<float>(rng.uniform()));
  }
  d.values = at::tensor(values).view({count, n}).to(ctx.loop.device);
  return d;
}

}  // namespace dama::recon

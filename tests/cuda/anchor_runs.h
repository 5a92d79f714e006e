#pragma once
// A random anchored-to-world problem and its runs through the CPU loop and the CUDA kernels of
// model/kernels/anchor_math.h (the kernel check, without libtorch).
#include <cstdint>
#include <random>
#include <vector>

#include "cuda/kernel_runs.h"
#include "dama/model/cuda/anchor_cuda.h"

namespace dama::cuda_checks {

struct AnchorProblem {
  std::vector<int64_t> face_id, faces;
  std::vector<float> bary_logits, offset_raw, offset_base, rot_rel;
  std::vector<float> vertices, vertex_normals, face_quats, delta_min;
  std::vector<float> d_means, d_quats;  // cotangents
  bool lifted = true, positive = true;
  int64_t count() const { return static_cast<int64_t>(face_id.size()); }
};

// Random corners' normals make many folded faces (tilted normals); offsets reach softplus's
// threshold; Gaussian 0 has a zero rotation (a clamped length).
inline AnchorProblem random_anchor_problem(int64_t n, bool lifted, bool positive, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> normal(0, 1);
  auto uniform = [&](double lo, double hi) { return float(lo + (hi - lo) * unit(rng)); };
  auto unit_vector = [&](int k, std::vector<float>& out) {
    std::vector<double> v(k);
    double len = 0;
    for (auto& x : v) {
      x = normal(rng);
      len += x * x;
    }
    for (double x : v) out.push_back(float(x / std::sqrt(len)));
  };
  const int64_t V = 200, F = 300;
  AnchorProblem p;
  p.lifted = lifted;
  p.positive = positive;
  for (int64_t i = 0; i < 3 * V; ++i) p.vertices.push_back(uniform(-0.5, 0.5));
  for (int64_t i = 0; i < V; ++i) unit_vector(3, p.vertex_normals);
  for (int64_t i = 0; i < 3 * F; ++i) p.faces.push_back(static_cast<int64_t>(unit(rng) * V) % V);
  for (int64_t i = 0; i < F; ++i) unit_vector(4, p.face_quats);
  for (int64_t i = 0; i < F; ++i) p.delta_min.push_back(uniform(0, 0.01));
  for (int64_t i = 0; i < n; ++i) {
    p.face_id.push_back(static_cast<int64_t>(unit(rng) * F) % F);
    for (int k = 0; k < 3; ++k) p.bary_logits.push_back(float(2 * normal(rng)));
    p.offset_raw.push_back(uniform(-10, 25));
    p.offset_base.push_back(uniform(0, 0.01));
    for (int k = 0; k < 4; ++k) p.rot_rel.push_back(i == 0 ? 0.f : float(normal(rng)));
    for (int k = 0; k < 3; ++k) p.d_means.push_back(float(normal(rng)));
    for (int k = 0; k < 4; ++k) p.d_quats.push_back(float(normal(rng)));
  }
  return p;
}

struct AnchorRun {
  std::vector<float> means, quats, d_bary_logits, d_offset_raw, d_rot_rel;
};

// The kernels' inputs over the given arrays (host or device pointers alike).
template <typename Arrays>
model::kernels::AnchorInputs<float> anchor_inputs(const AnchorProblem& p, const Arrays& a) {
  model::kernels::AnchorInputs<float> in{};
  in.face_id = a.face_id;
  in.bary_logits = a.bary_logits;
  in.faces = a.faces;
  in.vertices = a.vertices;
  in.count = p.count();
  in.lifted = p.lifted;
  in.positive = p.positive;
  in.min_elevation = 0.2f;
  if (p.lifted) {
    in.offset_raw = a.offset_raw;
    in.offset_base = a.offset_base;
    in.rot_rel = a.rot_rel;
    in.vertex_normals = a.vertex_normals;
    in.face_quats = a.face_quats;
    in.delta_min = p.positive ? a.delta_min : nullptr;
  }
  return in;
}

struct HostArrays {
  const int64_t *face_id, *faces;
  const float *bary_logits, *offset_raw, *offset_base, *rot_rel, *vertices, *vertex_normals,
      *face_quats, *delta_min;
};

inline void size_anchor_run(AnchorRun& r, const AnchorProblem& p) {
  const size_t n = static_cast<size_t>(p.count());
  const float unset = std::numeric_limits<float>::quiet_NaN();
  r.means.assign(3 * n, unset);
  r.quats.assign(p.lifted ? 4 * n : 0, unset);
  r.d_bary_logits.assign(3 * n, unset);
  r.d_offset_raw.assign(p.lifted ? n : 0, unset);
  r.d_rot_rel.assign(p.lifted ? 4 * n : 0, unset);
}

inline float* data_or_null(std::vector<float>& v) {
  return v.empty() ? nullptr : v.data();
}

inline AnchorRun run_anchor_cpu(const AnchorProblem& p) {
  const HostArrays a{p.face_id.data(),    p.faces.data(),          p.bary_logits.data(),
                     p.offset_raw.data(), p.offset_base.data(),    p.rot_rel.data(),
                     p.vertices.data(),   p.vertex_normals.data(), p.face_quats.data(),
                     p.delta_min.data()};
  const auto in = anchor_inputs(p, a);
  AnchorRun r;
  size_anchor_run(r, p);
  const model::kernels::AnchorOutputs<float> out{r.means.data(), data_or_null(r.quats)};
  const model::kernels::AnchorGradients<float> grads{
      p.d_means.data(), p.lifted ? p.d_quats.data() : nullptr, r.d_bary_logits.data(),
      data_or_null(r.d_offset_raw), data_or_null(r.d_rot_rel)};
  for (int64_t i = 0; i < p.count(); ++i) {
    model::kernels::anchor_forward(in, i, out);
    model::kernels::anchor_backward(in, i, grads);
  }
  return r;
}

inline AnchorRun run_anchor_cuda(const AnchorProblem& p) {
  AnchorRun r;
  size_anchor_run(r, p);
  DeviceCopy<int64_t> face_id(p.face_id), faces(p.faces);
  DeviceCopy<float> bary_logits(p.bary_logits), offset_raw(p.offset_raw),
      offset_base(p.offset_base), rot_rel(p.rot_rel), vertices(p.vertices),
      vertex_normals(p.vertex_normals), face_quats(p.face_quats), delta_min(p.delta_min),
      d_means(p.d_means), d_quats(p.d_quats);
  DeviceCopy<float> means(r.means), quats(r.quats), d_bary(r.d_bary_logits),
      d_offset(r.d_offset_raw), d_rot(r.d_rot_rel);
  const HostArrays a{face_id.ptr, faces.ptr,    bary_logits.ptr,    offset_raw.ptr, offset_base.ptr,
                     rot_rel.ptr, vertices.ptr, vertex_normals.ptr, face_quats.ptr, delta_min.ptr};
  const auto in = anchor_inputs(p, a);
  model::cuda::anchor_forward(
      in, model::kernels::AnchorOutputs<float>{means.ptr, p.lifted ? quats.ptr : nullptr});
  model::cuda::anchor_backward(
      in, model::kernels::AnchorGradients<float>{d_means.ptr, p.lifted ? d_quats.ptr : nullptr,
                                                 d_bary.ptr, p.lifted ? d_offset.ptr : nullptr,
                                                 p.lifted ? d_rot.ptr : nullptr});
  render::cuda::synchronize();
  means.to_host(r.means);
  quats.to_host(r.quats);
  d_bary.to_host(r.d_bary_logits);
  d_offset.to_host(r.d_offset_raw);
  d_rot.to_host(r.d_rot_rel);
  return r;
}

}  // namespace dama::cuda_checks

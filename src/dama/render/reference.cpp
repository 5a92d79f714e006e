#include "dama/render/reference.h"

#include <torch/torch.h>

#include <limits>
#include <vector>

namespace dama::render {
namespace {

using at::Tensor;

// Per-splat quantities of the projection, restricted to the visible splats in front-to-back order.
struct DenseSplats {
  Tensor mu, mv, mw;  // (N,3) rows of M
  Tensor cx, cy;      // (N)
  Tensor opacity;     // (N)
  Tensor normal;      // (N,3) world, camera-facing
  Tensor features;    // (N,C)
};

Tensor axis_tensor(const Tensor& q, int column) {
  const Tensor w = q.select(1, 0), x = q.select(1, 1), y = q.select(1, 2), z = q.select(1, 3);
  switch (column) {
    case 0:
      return at::stack({1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)}, 1);
    case 1:
      return at::stack({2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)}, 1);
    default:
      return at::stack({2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)}, 1);
  }
}

DenseSplats project_dense(const Splats& s, const geometry::Camera& cam,
                          const RasterSettings& settings) {
  const auto opts = s.means.options();
  const int64_t n = s.means.size(0);
  Tensor R = at::empty({3, 3}, at::kDouble), t = at::empty({3}, at::kDouble);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R[r][c] = cam.world_to_camera[4 * r + c];
    t[r] = cam.world_to_camera[4 * r + 3];
  }
  const Tensor K = at::tensor(std::vector<double>(cam.K.begin(), cam.K.end()), at::kDouble)
                       .view({3, 3})
                       .to(opts.dtype());
  R = R.to(opts.dtype());
  t = t.to(opts.dtype());

  const Tensor q = s.quats;
  const Tensor n2 = (q * q).sum(1);
  const Tensor q_ok = n2 > 1e-30;
  const Tensor identity = at::tensor({1.0, 0.0, 0.0, 0.0}, opts).expand({n, 4});
  const Tensor q_safe = at::where(q_ok.unsqueeze(1), q, identity);
  const Tensor qn = q_safe / q_safe.norm(2, 1, true);
  const Tensor tu = axis_tensor(qn, 0), tv = axis_tensor(qn, 1), tw = axis_tensor(qn, 2);

  const Tensor pc = at::matmul(s.means, R.t()) + t;
  const Tensor au = at::matmul(s.scales.select(1, 0).unsqueeze(1) * tu, R.t());
  const Tensor av = at::matmul(s.scales.select(1, 1).unsqueeze(1) * tv, R.t());
  const Tensor nc = at::matmul(tw, R.t());
  const Tensor sign = at::where((nc * pc).sum(1) < 0, 1.0, -1.0).to(opts.dtype()).detach();

  const Tensor X = at::stack({au, av, pc}, 2);  // (N,3,3): X[:, :, c] is column c
  const Tensor M = at::matmul(K, X);            // (N,3,3)
  const Tensor mu = M.select(1, 0), mv = M.select(1, 1), mw = M.select(1, 2);
  const Tensor tt = at::tensor({9.0, 9.0, -1.0}, opts);
  const Tensor d = (tt * mw * mw).sum(1);
  const Tensor depth = pc.select(1, 2);
  Tensor opacity = s.opacities.reshape({n});
  if (settings.antialiased) {
    // J = ∂(pixel)/∂(u,v) at the centre, from the rows of M: (m_k w_2 − m_2 w_k) / w_2².
    const Tensor w2 = mw.select(1, 2).clamp_min(settings.near_plane);  // culled where smaller
    const auto jac = [&](const Tensor& m, int k) {
      return (m.select(1, k) * w2 - m.select(1, 2) * mw.select(1, k)) / (w2 * w2);
    };
    const Tensor j00 = jac(mu, 0), j01 = jac(mu, 1), j10 = jac(mv, 0), j11 = jac(mv, 1);
    const double var = settings.antialias_variance;
    const Tensor a = j00 * j00 + j01 * j01 + var, c = j10 * j10 + j11 * j11 + var,
                 b = j00 * j10 + j01 * j11;
    opacity = opacity * (j00 * j11 - j01 * j10).abs() / (a * c - b * b).sqrt();
  }
  Tensor valid = q_ok & (d < 0) & (depth >= settings.near_plane) & (depth <= settings.far_plane) &
                 (opacity >= 1.0 / 255.0);
  const Tensor d_safe = at::where(valid, d, at::full_like(d, -1.0));
  const Tensor cx = (tt * mu * mw).sum(1) / d_safe;
  const Tensor cy = (tt * mv * mw).sum(1) / d_safe;

  // Front to back by the float32 centre depth, ties by index (as the kernels sort).
  const Tensor key = at::where(valid, depth.detach().to(at::kFloat),
                               at::full({n}, std::numeric_limits<float>::infinity(), at::kFloat));
  const Tensor sorted = std::get<1>(key.sort(/*stable=*/true, 0, false));
  const Tensor keep = sorted.index({valid.index({sorted})});

  DenseSplats out;
  out.mu = mu.index_select(0, keep);
  out.mv = mv.index_select(0, keep);
  out.mw = mw.index_select(0, keep);
  out.cx = cx.index_select(0, keep);
  out.cy = cy.index_select(0, keep);
  out.opacity = opacity.index_select(0, keep);
  out.normal = (sign.unsqueeze(1) * tw).index_select(0, keep);
  out.features = s.features.index_select(0, keep);
  return out;
}

struct DenseImage {
  Tensor features, alpha, depth_sum, normals, median;  // (P,C), (P), (P), (P,3), (P)
};

// Composites the pixels with centres (xs, ys), each (P,1), against all splats.
DenseImage composite(const DenseSplats& s, const Tensor& xs, const Tensor& ys) {
  const auto col = [](const Tensor& m, int k) { return m.select(1, k).unsqueeze(0); };  // (1,N)
  Tensor hu[3], hv[3];
  for (int k = 0; k < 3; ++k) {
    hu[k] = xs * col(s.mw, k) - col(s.mu, k);
    hv[k] = ys * col(s.mw, k) - col(s.mv, k);
  }
  const Tensor p0 = hu[1] * hv[2] - hu[2] * hv[1];
  const Tensor p1 = hu[2] * hv[0] - hu[0] * hv[2];
  const Tensor p2 = hu[0] * hv[1] - hu[1] * hv[0];
  const Tensor nonparallel = p2 != 0;
  const Tensor p2_safe = at::where(nonparallel, p2, at::ones_like(p2));
  const Tensor u = p0 / p2_safe, v = p1 / p2_safe;
  const Tensor rho3 = u * u + v * v;
  const Tensor dx = xs - s.cx.unsqueeze(0), dy = ys - s.cy.unsqueeze(0);
  const Tensor rho2 = 8 * (dx * dx + dy * dy);  // the low-pass filter, σ = √2/4 px
  const Tensor lowpass = (rho3 <= rho2).logical_not();
  const Tensor rho = at::where(lowpass, rho2, rho3);
  const Tensor G = at::exp(-0.5 * rho);
  const Tensor a = s.opacity.unsqueeze(0) * G;
  const Tensor alpha = at::where(a > 0.99, at::full_like(a, 0.99), a);
  const Tensor used = nonparallel & (rho <= 9.0) & (alpha < 1.0 / 255.0).logical_not();
  const Tensor z = at::where(lowpass, col(s.mw, 2).expand_as(u),
                             col(s.mw, 0) * u + col(s.mw, 1) * v + col(s.mw, 2));

  const Tensor alpha_eff = at::where(used, alpha, at::zeros_like(alpha));
  const Tensor one_minus = 1 - alpha_eff;
  const Tensor running = at::cumprod(one_minus, 1);  // T after each splat
  const Tensor alive = (running >= 1e-4).detach();   // the pixel has not stopped yet
  const Tensor T_before = at::cat(
      {at::ones_like(running.narrow(1, 0, 1)), running.narrow(1, 0, running.size(1) - 1)}, 1);
  const Tensor w = alpha_eff * T_before * alive;
  const Tensor T_final = at::where(alive, one_minus, at::ones_like(one_minus)).prod(1);

  DenseImage img;
  img.features = at::matmul(w, s.features);
  img.alpha = 1 - T_final;
  img.depth_sum = (w * z).sum(1);
  img.normals = at::matmul(w, s.normal);
  // Median: z of the last contributor whose incoming transmittance exceeds 0.5.
  const Tensor median_ok = (used & alive & (T_before > 0.5)).detach();
  const Tensor rank = at::arange(1, u.size(1) + 1, at::kLong).unsqueeze(0);
  const Tensor last = (median_ok.to(at::kLong) * rank).amax(1);  // 0: none
  const Tensor picked = z.detach().gather(1, (last - 1).clamp_min(0).unsqueeze(1)).squeeze(1);
  img.median = at::where(last > 0, picked, at::zeros_like(picked));
  return img;
}

}  // namespace

RenderResult reference_rasterize(const Splats& splats, const geometry::Camera& camera,
                                 const RasterSettings& settings) {
  const int64_t C = validate_splats(splats, settings);
  geometry::validate_camera(camera, camera.name.empty() ? "camera" : "camera " + camera.name);
  const auto opts = splats.means.options();
  const int64_t H = camera.height, W = camera.width;
  const DenseSplats s = project_dense(splats, camera, settings);
  const int64_t n = s.opacity.size(0);

  std::vector<Tensor> features, alpha, depth_sum, normals, median;
  if (n == 0) {
    features.push_back(at::zeros({H * W, C}, opts));
    alpha.push_back(at::zeros({H * W}, opts));
    depth_sum.push_back(at::zeros({H * W}, opts));
    normals.push_back(at::zeros({H * W, 3}, opts));
    median.push_back(at::zeros({H * W}, opts));
  } else {
    const int64_t budget = 1 << 21;  // pixel × splat pairs per chunk
    const int64_t rows = std::max<int64_t>(1, budget / (W * n));
    for (int64_t r0 = 0; r0 < H; r0 += rows) {
      const int64_t r1 = std::min(H, r0 + rows);
      const Tensor ys = (at::arange(r0, r1, opts) + 0.5).repeat_interleave(W).unsqueeze(1);
      const Tensor xs = (at::arange(0, W, opts) + 0.5).repeat({r1 - r0}).unsqueeze(1);
      DenseImage img = composite(s, xs, ys);
      features.push_back(img.features);
      alpha.push_back(img.alpha);
      depth_sum.push_back(img.depth_sum);
      normals.push_back(img.normals);
      median.push_back(img.median);
    }
  }
  RenderResult r;
  r.alpha = at::cat(alpha).view({H, W, 1});
  r.features = at::cat(features).view({H, W, C});
  if (settings.background.defined()) {
    r.features = r.features + (1 - r.alpha) * settings.background.to(opts.dtype()).view({1, 1, C});
  }
  const Tensor D = at::cat(depth_sum).view({H, W, 1});
  r.depth = D / at::where(r.alpha > 0, r.alpha, at::ones_like(r.alpha));
  r.normals = at::cat(normals).view({H, W, 3});
  r.median_depth = at::cat(median).view({H, W, 1}).detach();
  return r;
}

}  // namespace dama::render

#pragma once
// One ray–splat evaluation and its VJP for one pixel, in scalar code that compiles for the host
// and, under nvcc, for the device: the CUDA kernels' per-pixel math. Every expression is written
// in the order of the CPU's SIMD kernels (lanes.h), so that without FMA contraction both round
// alike (tests/test_render_pixel_math.cpp checks them against each other).
#include <cmath>
#include <cstdint>
#include <cstring>

#include "dama/render/cpu/splat_math.h"

#if defined(__CUDACC__)
#define DAMA_PIXEL_INLINE __host__ __device__ __forceinline__
#else
#define DAMA_PIXEL_INLINE inline __attribute__((always_inline))
#endif

namespace dama::render::cpu {

// e^x for x in [−87, 0]: float a Cephes-style polynomial (the SIMD kernels' one, lane for lane),
// double the library's exp.
DAMA_PIXEL_INLINE float exp_nonpositive_scalar(float x) {
  const int32_t n = static_cast<int32_t>(x * 1.44269504088896341f - 0.5f);  // ≈ round(x/ln 2)
  const float fn = static_cast<float>(n);
  const float r = (x - fn * 0.693359375f) + fn * 2.12194440e-4f;
  const float r2 = r * r;
  const float r4 = r2 * r2;
  const float lo = 5.0000001201e-1f + r * 1.6666665459e-1f;
  const float mid = 4.1665795894e-2f + r * 8.3334519073e-3f;
  const float hi = 1.3981999507e-3f + r * 1.9875691500e-4f;
  const float p = (lo + r2 * mid) + r4 * hi;
  const float y = (r2 * p + r) + 1.0f;
  const int32_t bits = (n + 127) * (1 << 23);  // 2^n as float bits, n ∈ [−126, 0]
#if defined(__CUDA_ARCH__)
  const float scale = __int_as_float(bits);
#else
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
#endif
  return y * scale;
}
DAMA_PIXEL_INLINE double exp_nonpositive_scalar(double x) {
  return std::exp(x);
}

// What every pixel of one row shares for one splat. With h_v = hv0 + dy M_w fixed along the row,
// p̃(dx) = (hu0 + dx M_w) × h_v = a + dx b with a = hu0 × h_v, b = M_w × h_v.
template <typename S>
struct RowSetup {
  S a[3], b[3];  // p̃ = a + dx b
  S hv[3];       // h_v of this row
  S dy;          // row centre − splat centre
  S rho2_dy;     // 8 dy²
};

template <typename S>
DAMA_PIXEL_INLINE RowSetup<S> make_row_setup(const ProjectedSplat<S>& s, S py) {
  RowSetup<S> r;
  r.dy = py - s.centre[1];
  for (int k = 0; k < 3; ++k) r.hv[k] = s.hv0[k] + r.dy * s.mw[k];
  const S* hu = s.hu0;
  const S* hv = r.hv;
  const S* mw = s.mw;
  r.a[0] = hu[1] * hv[2] - hu[2] * hv[1];
  r.a[1] = hu[2] * hv[0] - hu[0] * hv[2];
  r.a[2] = hu[0] * hv[1] - hu[1] * hv[0];
  r.b[0] = mw[1] * hv[2] - mw[2] * hv[1];
  r.b[1] = mw[2] * hv[0] - mw[0] * hv[2];
  r.b[2] = mw[0] * hv[1] - mw[1] * hv[0];
  r.rho2_dy = S(kFilterInvSq) * r.dy * r.dy;
  return r;
}

// Horizontal offset of pixel column `col` from the splat centre (equal, bit for bit, to the SIMD
// kernels' column_offsets: integers and halves are exact in either precision).
template <typename S>
DAMA_PIXEL_INLINE S column_offset(const ProjectedSplat<S>& s, int col) {
  return (S(col) + S(0.5)) - s.centre[0];
}

template <typename S>
DAMA_PIXEL_INLINE bool in_rect(const ProjectedSplat<S>& s, int col, int row) {
  return col >= s.rect[0] && col <= s.rect[2] && row >= s.rect[1] && row <= s.rect[3];
}

// One ray–splat evaluation. alpha = 0 means "skipped": ray parallel to the splat, outside the 3σ
// footprint (ρ > 9), or α < 1/255.
template <typename S>
struct PixelEval {
  S alpha;       // min(0.99, o G), or 0 when skipped
  S z;           // depth of this contribution
  S G;           // Gaussian value after the low-pass min
  S u, v;        // splat-space intersection
  S inv;         // 1 / p̃₃
  bool lowpass;  // the screen-space filter won the min
  bool clamped;  // the 0.99 clamp was active
};

template <typename S>
DAMA_PIXEL_INLINE PixelEval<S> eval_pixel(const ProjectedSplat<S>& s, const RowSetup<S>& row,
                                          S dx) {
  const S p0 = row.a[0] + dx * row.b[0];
  const S p1 = row.a[1] + dx * row.b[1];
  const S p2 = row.a[2] + dx * row.b[2];
  const bool crosses = p2 != S(0);
  PixelEval<S> e;
  e.inv = S(1) / (crosses ? p2 : S(1));
  e.u = p0 * e.inv;
  e.v = p1 * e.inv;
  const S rho3 = e.u * e.u + e.v * e.v;
  const S rho2 = S(kFilterInvSq) * dx * dx + row.rho2_dy;
  e.lowpass = !(rho3 <= rho2);
  const S rho = e.lowpass ? rho2 : rho3;
  const S cap = S(2 * kCutoffSq);  // anything beyond the cutoff is skipped anyway
  e.G = exp_nonpositive_scalar(S(-0.5) * (rho < cap ? rho : cap));
  const S a = s.opacity * e.G;
  e.clamped = a > S(kMaxAlpha);
  const S alpha = e.clamped ? S(kMaxAlpha) : a;
  const bool used = crosses && rho <= S(kCutoffSq) && !(alpha < S(kMinAlpha));
  e.alpha = used ? alpha : S(0);
  e.z = e.lowpass ? s.mw[2] : s.mw[0] * e.u + s.mw[1] * e.v + s.mw[2];
  return e;
}

// Adds the geometric part of one contribution's VJP (Slot::kHu .. Slot::kCentre + 1, 11 values)
// into slot, given ∂L/∂G (0 where the clamp was active) and ∂L/∂z. Nothing when !used.
template <typename S>
DAMA_PIXEL_INLINE void add_geometry_vjp(const ProjectedSplat<S>& s, const RowSetup<S>& row, S dx,
                                        const PixelEval<S>& e, bool used, S dL_dG, S dL_dz,
                                        S* slot) {
  if (!used) return;
  if (e.lowpass) {
    // ρ₂ = f‖x − c‖² (f = kFilterInvSq): ∂L/∂c = f G ∂L/∂G (x − c); z = M_w[2].
    const S k = S(kFilterInvSq) * e.G * dL_dG;
    slot[Slot::kMw + 2] += dL_dz;
    slot[Slot::kCentre + 0] += k * dx;
    slot[Slot::kCentre + 1] += k * row.dy;
    return;
  }
  // Intersection: ρ₃ = u² + v², z = M_w·(u, v, 1).
  const S du = -e.G * e.u * dL_dG + dL_dz * s.mw[0];
  const S dv = -e.G * e.v * dL_dG + dL_dz * s.mw[1];
  const S dp0 = du * e.inv, dp1 = dv * e.inv, dp2 = -(du * e.u + dv * e.v) * e.inv;
  const S* hv = row.hv;
  const S hu0 = s.hu0[0] + dx * s.mw[0], hu1 = s.hu0[1] + dx * s.mw[1],
          hu2 = s.hu0[2] + dx * s.mw[2];
  // ∂h_u = h_v × ∂p̃, ∂h_v = ∂p̃ × h_u.
  const S dhu[3] = {hv[1] * dp2 - hv[2] * dp1, hv[2] * dp0 - hv[0] * dp2,
                    hv[0] * dp1 - hv[1] * dp0};
  const S dhv[3] = {dp1 * hu2 - dp2 * hu1, dp2 * hu0 - dp0 * hu2, dp0 * hu1 - dp1 * hu0};
  for (int j = 0; j < 3; ++j) {
    slot[Slot::kHu + j] += dhu[j];
    slot[Slot::kHv + j] += dhv[j];
  }
  slot[Slot::kMw + 0] += dx * dhu[0] + row.dy * dhv[0] + dL_dz * e.u;
  slot[Slot::kMw + 1] += dx * dhu[1] + row.dy * dhv[1] + dL_dz * e.v;
  slot[Slot::kMw + 2] += dx * dhu[2] + row.dy * dhv[2] + dL_dz;
}

// The running state of one pixel in the forward pass, features apart.
template <typename S>
struct PixelForward {
  S T = S(1);
  S depth = S(0);
  S median = S(0);
  S normal[3] = {S(0), S(0), S(0)};
  int32_t last = 0;  // 1 + tile-list position of the last contributor
  bool done = false;
};

// Blends splat s (tile-list position + 1 = `contributor`, features f) into pixel (col, row):
// the CPU forward kernel's rule, one pixel at a time. features: the pixel's C accumulators.
template <typename S>
DAMA_PIXEL_INLINE void blend_splat(const ProjectedSplat<S>& s, const S* f, int channels, int col,
                                   int row, int32_t contributor, PixelForward<S>& px, S* features) {
  if (px.done || !in_rect(s, col, row)) return;
  const RowSetup<S> r = make_row_setup(s, S(row) + S(0.5));
  const PixelEval<S> e = eval_pixel(s, r, column_offset(s, col));
  if (!(e.alpha > S(0))) return;
  const S t = px.T;
  const S next = t * (S(1) - e.alpha);
  if (next < S(kMinTransmittance)) {  // stops before this splat
    px.done = true;
    return;
  }
  const S w = e.alpha * t;
  px.depth = px.depth + w * e.z;
  for (int k = 0; k < 3; ++k) px.normal[k] = px.normal[k] + w * s.normal[k];
  if (t > S(kMedianTransmittance)) px.median = e.z;
  px.T = next;
  px.last = contributor;
  for (int k = 0; k < channels; ++k) features[k] = features[k] + w * f[k];
}

// The running state of one pixel in the backward pass (front-to-back order walked backwards).
template <typename S>
struct PixelBackward {
  S T;        // transmittance behind the splat being visited (starts at final_T)
  S s_dot;    // Σ over the splats behind of w (∂L/∂(c, z, n) · (c, z, n))
  S final_T;  // T after the last blended splat
  int32_t last;
  S g_alpha, g_depth, g_normal[3];  // this pixel's cotangents (features apart)
};

// Adds pixel (col, row)'s share of splat s's gradient slot (Slot::size(C) values) into slot and
// un-blends s from the pixel's state. `position` is s's tile-list position. Returns whether the
// splat contributed at this pixel (slot untouched otherwise).
template <typename S>
DAMA_PIXEL_INLINE bool unblend_splat(const ProjectedSplat<S>& s, const S* f, int channels, int col,
                                     int row, int32_t position, PixelBackward<S>& px,
                                     const S* g_features, S* slot) {
  if (!in_rect(s, col, row)) return false;
  const RowSetup<S> r = make_row_setup(s, S(row) + S(0.5));
  const S dx = column_offset(s, col);
  const PixelEval<S> e = eval_pixel(s, r, dx);
  const bool valid = e.alpha > S(0) && position < px.last;
  if (!valid) return false;
  const S a = e.alpha;
  // ∂L/∂(this splat's colour, depth and normal) · (c, z, n) at this pixel.
  S qv = px.g_depth * e.z;
  for (int m = 0; m < 3; ++m) qv += px.g_normal[m] * s.normal[m];
  for (int c = 0; c < channels; ++c) qv += g_features[c] * f[c];
  const S inv_one_minus = S(1) / (S(1) - a);  // 1 − α ≥ 0.01
  const S t = px.T * inv_one_minus;           // T in front of this splat
  const S w = a * t;
  const S sd = px.s_dot;
  const S dalpha = t * qv - (sd - px.g_alpha * px.final_T) * inv_one_minus;
  px.s_dot = sd + w * qv;
  px.T = t;
  const S dL_dG = e.clamped ? S(0) : s.opacity * dalpha;
  if (!e.clamped) slot[Slot::kOpacity] += e.G * dalpha;
  for (int m = 0; m < 3; ++m) slot[Slot::kNormal + m] += w * px.g_normal[m];
  add_geometry_vjp(s, r, dx, e, true, dL_dG, w * px.g_depth, slot);
  for (int c = 0; c < channels; ++c) slot[Slot::kFeatures + c] += w * g_features[c];
  return true;
}

}  // namespace dama::render::cpu

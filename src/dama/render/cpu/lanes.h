#pragma once
// Per-pixel 2DGS evaluation and its VJP on packs of pixels of one row: GCC/Clang vector extensions,
// explicitly SIMD and branch-free (4 float lanes with SSE2, 8 with AVX2). The same templates run on
// double packs (finite-difference tests), so both precisions share one code path. No FMA
// contraction happens (neither SSE2 nor AVX2 without FMA has it), so every pack width rounds alike
// and gives bit-identical results.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "dama/render/cpu/pixel_math.h"
#include "dama/render/cpu/splat_math.h"

namespace dama::render::cpu {

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"  // wide packs only live inside always-inlined code
#endif

#define DAMA_LANES_INLINE inline __attribute__((always_inline))

// Bytes: 16 (SSE2, the x86-64 baseline) or 32 (AVX2, chosen at run time where the CPU has it).
template <typename Scalar, int Bytes>
struct Pack;
template <int Bytes>
struct Pack<float, Bytes> {
  typedef float S;
  typedef float V __attribute__((vector_size(Bytes)));
  typedef int32_t M __attribute__((vector_size(Bytes)));  // lane masks: 0 or −1
  typedef int32_t Int;                                    // integer lane type
  static constexpr int kLanes = Bytes / 4;
};
template <int Bytes>
struct Pack<double, Bytes> {
  typedef double S;
  typedef double V __attribute__((vector_size(Bytes)));
  typedef int64_t M __attribute__((vector_size(Bytes)));
  typedef int64_t Int;
  static constexpr int kLanes = Bytes / 8;
};
constexpr int kMaxLanes = 8;  // the widest pack (AVX2 floats): scratch padding

template <class P>
DAMA_LANES_INLINE typename P::V broadcast(typename P::S x) {
  return typename P::V{} + x;
}
template <class P>
DAMA_LANES_INLINE typename P::V load(const typename P::S* p) {
  typename P::V v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
template <class P>
DAMA_LANES_INLINE void store(typename P::S* p, const typename P::V& v) {
  std::memcpy(p, &v, sizeof v);
}
template <class P>
DAMA_LANES_INLINE typename P::M load_int(const typename P::Int* p) {
  typename P::M v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
template <class P>
DAMA_LANES_INLINE void store_int(typename P::Int* p, const typename P::M& v) {
  std::memcpy(p, &v, sizeof v);
}
template <class P>
DAMA_LANES_INLINE typename P::V lane_index() {
  typename P::V v;
  for (int i = 0; i < P::kLanes; ++i) v[i] = typename P::S(i);
  return v;
}
template <class P>
DAMA_LANES_INLINE int count_lanes(const typename P::M& m) {
  int n = 0;
  for (int i = 0; i < P::kLanes; ++i) n += m[i] != 0 ? 1 : 0;
  return n;
}

// e^x for x in [−87, 0]. float: a Cephes-style polynomial (≈1e-7 relative error); double: std::exp
// per lane.
template <class P>
DAMA_LANES_INLINE typename P::V exp_nonpositive(const typename P::V& x) {
  using V = typename P::V;
  using M = typename P::M;
  if constexpr (std::is_same_v<typename P::S, float>) {
    const M n = __builtin_convertvector(x * 1.44269504088896341f - 0.5f, M);  // ≈ round(x/ln 2)
    const V fn = __builtin_convertvector(n, V);
    const V r = (x - fn * 0.693359375f) + fn * 2.12194440e-4f;  // x − n ln 2
    // e^r ≈ 1 + r + r² p(r), p of degree 5 evaluated in Estrin's scheme (short dependency chains).
    const V r2 = r * r;
    const V r4 = r2 * r2;
    const V lo = 5.0000001201e-1f + r * 1.6666665459e-1f;
    const V mid = 4.1665795894e-2f + r * 8.3334519073e-3f;
    const V hi = 1.3981999507e-3f + r * 1.9875691500e-4f;
    const V p = (lo + r2 * mid) + r4 * hi;
    const V y = (r2 * p + r) + 1.0f;
    const M bits = (n + 127) << 23;  // 2^n as float bits, n ∈ [−126, 0]
    V scale;
    std::memcpy(&scale, &bits, sizeof scale);
    return y * scale;
  } else {
    V y;
    for (int i = 0; i < P::kLanes; ++i) y[i] = std::exp(x[i]);
    return y;
  }
}

// Horizontal offsets from the splat centre of the pixel columns col0 .. col0 + lanes − 1 (one
// expression everywhere, so the forward and the backward see bit-identical values).
template <class P>
DAMA_LANES_INLINE typename P::V column_offsets(const ProjectedSplat<typename P::S>& s, int col0) {
  using S = typename P::S;
  return (lane_index<P>() + (S(col0) + S(0.5))) - s.centre[0];
}

// One ray–splat evaluation per lane. alpha = 0 means "skipped there": ray parallel to the splat
// (p̃₃ = 0), outside the 3σ footprint (ρ > 9), or α < 1/255.
template <class P>
struct LanePack {
  typename P::V alpha;    // min(0.99, o G), or 0 when skipped
  typename P::V z;        // depth of this contribution
  typename P::V G;        // Gaussian value after the low-pass min
  typename P::V u, v;     // splat-space intersection
  typename P::V inv;      // 1 / p̃₃
  typename P::M lowpass;  // the screen-space filter won the min
  typename P::M clamped;  // the 0.99 clamp was active
};

template <class P>
DAMA_LANES_INLINE LanePack<P> eval_lanes(const ProjectedSplat<typename P::S>& s,
                                         const RowSetup<typename P::S>& row,
                                         const typename P::V& dx) {
  using S = typename P::S;
  using V = typename P::V;
  using M = typename P::M;
  const V p0 = row.a[0] + dx * row.b[0];
  const V p1 = row.a[1] + dx * row.b[1];
  const V p2 = row.a[2] + dx * row.b[2];
  const M crosses = p2 != S(0);
  const V one = broadcast<P>(S(1));
  LanePack<P> e;
  e.inv = one / (crosses ? p2 : one);
  e.u = p0 * e.inv;
  e.v = p1 * e.inv;
  const V rho3 = e.u * e.u + e.v * e.v;
  const V rho2 = S(kFilterInvSq) * dx * dx + row.rho2_dy;
  e.lowpass = ~(rho3 <= rho2);
  const V rho = e.lowpass ? rho2 : rho3;
  const V cap = broadcast<P>(S(2 * kCutoffSq));  // anything beyond the cutoff is skipped anyway
  e.G = exp_nonpositive<P>(S(-0.5) * (rho < cap ? rho : cap));
  const V a = s.opacity * e.G;
  e.clamped = a > S(kMaxAlpha);
  const V alpha = e.clamped ? broadcast<P>(S(kMaxAlpha)) : a;
  const M used = crosses & (rho <= S(kCutoffSq)) & ~(alpha < S(kMinAlpha));
  e.alpha = used ? alpha : V{};
  e.z = e.lowpass ? broadcast<P>(s.mw[2]) : s.mw[0] * e.u + s.mw[1] * e.v + s.mw[2];
  return e;
}

// The geometric part of one contribution's VJP per lane, given ∂L/∂G (0 where the clamp was
// active) and ∂L/∂z; adds Slot::kHu .. Slot::kCentre + 1 (11 values) into acc (planes of
// `stride`), zero where !used.
template <class P>
DAMA_LANES_INLINE void accumulate_geometry_vjp(
    const ProjectedSplat<typename P::S>& s, const RowSetup<typename P::S>& row,
    const typename P::V& dx, const LanePack<P>& e, const typename P::M& used,
    const typename P::V& dL_dG, const typename P::V& dL_dz, typename P::S* acc, int stride) {
  using S = typename P::S;
  using V = typename P::V;
  using M = typename P::M;
  // Intersection branch: ρ₃ = u² + v², z = M_w·(u, v, 1).
  const V du = -e.G * e.u * dL_dG + dL_dz * s.mw[0];
  const V dv = -e.G * e.v * dL_dG + dL_dz * s.mw[1];
  const V dp0 = du * e.inv, dp1 = dv * e.inv, dp2 = -(du * e.u + dv * e.v) * e.inv;
  const S* hv = row.hv;
  const V hu0 = s.hu0[0] + dx * s.mw[0], hu1 = s.hu0[1] + dx * s.mw[1],
          hu2 = s.hu0[2] + dx * s.mw[2];
  // ∂h_u = h_v × ∂p̃, ∂h_v = ∂p̃ × h_u.
  const V dhu[3] = {hv[1] * dp2 - hv[2] * dp1, hv[2] * dp0 - hv[0] * dp2,
                    hv[0] * dp1 - hv[1] * dp0};
  const V dhv[3] = {dp1 * hu2 - dp2 * hu1, dp2 * hu0 - dp0 * hu2, dp0 * hu1 - dp1 * hu0};
  const V dmw[3] = {dx * dhu[0] + row.dy * dhv[0] + dL_dz * e.u,
                    dx * dhu[1] + row.dy * dhv[1] + dL_dz * e.v,
                    dx * dhu[2] + row.dy * dhv[2] + dL_dz};
  // Low-pass branch: ρ₂ = f‖x − c‖² (f = kFilterInvSq), ∂L/∂c = f G ∂L/∂G (x − c); z = M_w[2].
  const V k = S(kFilterInvSq) * e.G * dL_dG;
  const M isect = used & ~e.lowpass;
  const M filt = used & e.lowpass;
  const V zero{};
  auto add = [&](int plane, const V& value) {
    S* p = acc + plane * stride;
    store<P>(p, load<P>(p) + value);
  };
  for (int j = 0; j < 3; ++j) {
    add(Slot::kHu + j, isect ? dhu[j] : zero);
    add(Slot::kHv + j, isect ? dhv[j] : zero);
  }
  add(Slot::kMw + 0, isect ? dmw[0] : zero);
  add(Slot::kMw + 1, isect ? dmw[1] : zero);
  add(Slot::kMw + 2, isect ? dmw[2] : (filt ? dL_dz : zero));
  add(Slot::kCentre + 0, filt ? k * dx : zero);
  add(Slot::kCentre + 1, filt ? k * row.dy : zero);
}

#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

}  // namespace dama::render::cpu

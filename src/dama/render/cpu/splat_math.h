#pragma once
// 2DGS surfel math shared by the CPU and the CUDA kernels: per-splat projection, bounding box and
// the per-splat VJP (in double), the data layout of a projected splat and of a gradient slot. The
// per-pixel evaluation is in lanes.h (SIMD, CPU) and pixel_math.h (scalar, CUDA). Plain C++ on
// plain structs: no libtorch, no heap, no std containers; __host__ __device__ under nvcc.
//
// Notation (docs/rasterizer.md): M = K·[a_u | a_v | p_c] with a_u = R_c s_u t_u, a_v = R_c s_v t_v,
// p_c = R_c p + t_c; rows M_u, M_v, M_w. The per-pixel code works in coordinates relative to the
// splat's screen centre c: h_u = x M_w − M_u = hu0 + (x − c_x) M_w with hu0 = c_x M_w − M_u, which
// keeps float32 evaluation well conditioned far from the principal point.
#include <cmath>
#include <cstdint>

#if defined(__CUDACC__)
#define DAMA_HOST_DEVICE __host__ __device__
#else
#define DAMA_HOST_DEVICE
#endif

namespace dama::render::cpu {

constexpr double kCutoffSq = 9.0;  // 3σ in splat space: ρ ≤ 9
constexpr double kFilterInvSq = 8.0;  // low-pass: ρ₂ = 8‖x − c‖² (σ = √2/4 px; docs/rasterizer.md)
constexpr double kMinRadius = 1.0606601717798212;  // 3σ of the low-pass filter, px
constexpr double kBoxMargin = 1e-2;                // px added to the culling box
constexpr double kMaxAlpha = 0.99;
constexpr double kMinAlpha = 1.0 / 255.0;
constexpr double kMinTransmittance = 1e-4;
constexpr double kMedianTransmittance = 0.5;

// Camera in plain numbers (OpenCV convention, pixel centres at +0.5).
struct CameraParams {
  double R[9];  // world → camera rotation, row-major
  double t[3];  // world → camera translation
  double K[9];  // intrinsics, row-major, last row 0 0 1
  int width;
  int height;
  double near_plane;
  double far_plane;
  // > 0: each opacity is drawn scaled by the anti-aliasing factor with this σ² (px²,
  // drawn_opacity()); 0: as given.
  double antialias_variance = 0;
};

// What the per-pixel kernels need of one visible splat.
template <typename S>
struct ProjectedSplat {
  S hu0[3];     // c_x M_w − M_u
  S hv0[3];     // c_y M_w − M_v
  S mw[3];      // M_w
  S centre[2];  // c: centre of the screen bounding box (also the low-pass filter centre)
  S normal[3];  // world-frame surfel normal, flipped to face the camera
  S opacity;
  float depth;      // camera-space z of the centre: the sort key
  int32_t rect[4];  // inclusive pixel rectangle inside the image: col0, row0, col1, row1
};

// Per-splat quantities of the projection, in double (shared by the projection and its VJP).
struct SplatGeometry {
  double qn[4];                // normalised quaternion (w, x, y, z)
  double qnorm;                // |q| before normalisation
  double tu[3], tv[3], tw[3];  // world-frame axes (columns of R(q))
  double mu[3], mv[3], mw[3];  // rows of M
  double d;                    // Σ t·M_w², t = (9, 9, −1)
  double cx, cy;               // bounding-box centre
  double hx, hy;               // half extents of the 3σ ellipse (clamped to ≥ 0.01)
  double sign;                 // +1 when t_w faces the camera, −1 otherwise
  double depth;                // camera-space z of the centre
};

DAMA_HOST_DEVICE inline double dot3(const double* a, const double* b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// Rotation matrix columns of a unit quaternion (w, x, y, z).
DAMA_HOST_DEVICE inline void quat_axes(const double* q, double* tu, double* tv, double* tw) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  tu[0] = 1 - 2 * (y * y + z * z);
  tu[1] = 2 * (x * y + w * z);
  tu[2] = 2 * (x * z - w * y);
  tv[0] = 2 * (x * y - w * z);
  tv[1] = 1 - 2 * (x * x + z * z);
  tv[2] = 2 * (y * z + w * x);
  tw[0] = 2 * (x * z + w * y);
  tw[1] = 2 * (y * z - w * x);
  tw[2] = 1 - 2 * (x * x + y * y);
}

// VJP of quat_axes: (∂t_u, ∂t_v, ∂t_w) → ∂q for a unit q.
DAMA_HOST_DEVICE inline void quat_axes_vjp(const double* q, const double* a, const double* b,
                                           const double* c, double* dq) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  dq[0] = 2 * (a[1] * z - a[2] * y - b[0] * z + b[2] * x + c[0] * y - c[1] * x);
  dq[1] = 2 * (a[1] * y + a[2] * z + b[0] * y - 2 * b[1] * x + b[2] * w + c[0] * z - c[1] * w -
               2 * c[2] * x);
  dq[2] = 2 * (-2 * a[0] * y + a[1] * x - a[2] * w + b[0] * x + b[2] * z + c[0] * w + c[1] * z -
               2 * c[2] * y);
  dq[3] = 2 * (-2 * a[0] * z + a[1] * w + a[2] * x - b[0] * w - 2 * b[1] * z + b[2] * y + c[0] * x +
               c[1] * y);
}

// Projection of one splat. Returns false when the splat is culled: a zero or non-finite
// quaternion, centre depth outside [near, far], or a 3σ disc reaching the camera plane (d ≥ 0,
// which includes d = 0; the screen ellipse is then unbounded). Non-finite inputs are culled.
DAMA_HOST_DEVICE inline bool splat_geometry(const double* mean, const double* quat,
                                            const double* scale, const CameraParams& cam,
                                            SplatGeometry* g) {
  const double n2 = quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3];
  if (!(n2 > 1e-30) || !std::isfinite(n2)) return false;
  g->qnorm = std::sqrt(n2);
  for (int k = 0; k < 4; ++k) g->qn[k] = quat[k] / g->qnorm;
  quat_axes(g->qn, g->tu, g->tv, g->tw);

  const double* R = cam.R;
  double pc[3], au[3], av[3], nc[3];
  for (int r = 0; r < 3; ++r) {
    pc[r] = R[3 * r] * mean[0] + R[3 * r + 1] * mean[1] + R[3 * r + 2] * mean[2] + cam.t[r];
    au[r] = scale[0] * (R[3 * r] * g->tu[0] + R[3 * r + 1] * g->tu[1] + R[3 * r + 2] * g->tu[2]);
    av[r] = scale[1] * (R[3 * r] * g->tv[0] + R[3 * r + 1] * g->tv[1] + R[3 * r + 2] * g->tv[2]);
    nc[r] = R[3 * r] * g->tw[0] + R[3 * r + 1] * g->tw[1] + R[3 * r + 2] * g->tw[2];
  }
  g->depth = pc[2];
  if (!(pc[2] >= cam.near_plane && pc[2] <= cam.far_plane)) return false;
  g->sign = dot3(nc, pc) < 0 ? 1.0 : -1.0;

  const double* K = cam.K;
  double* rows[3] = {g->mu, g->mv, g->mw};
  const double* cols[3] = {au, av, pc};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      rows[r][c] = K[3 * r] * cols[c][0] + K[3 * r + 1] * cols[c][1] + K[3 * r + 2] * cols[c][2];
    }
  }
  const double* mw = g->mw;
  g->d = kCutoffSq * (mw[0] * mw[0] + mw[1] * mw[1]) - mw[2] * mw[2];
  if (!(g->d < 0)) return false;
  const double* mu = g->mu;
  const double* mv = g->mv;
  g->cx = (kCutoffSq * (mu[0] * mw[0] + mu[1] * mw[1]) - mu[2] * mw[2]) / g->d;
  g->cy = (kCutoffSq * (mv[0] * mw[0] + mv[1] * mw[1]) - mv[2] * mw[2]) / g->d;
  const double ex =
      g->cx * g->cx - (kCutoffSq * (mu[0] * mu[0] + mu[1] * mu[1]) - mu[2] * mu[2]) / g->d;
  const double ey =
      g->cy * g->cy - (kCutoffSq * (mv[0] * mv[0] + mv[1] * mv[1]) - mv[2] * mv[2]) / g->d;
  g->hx = std::sqrt(ex > 1e-4 ? ex : 1e-4);
  g->hy = std::sqrt(ey > 1e-4 ? ey : 1e-4);
  return std::isfinite(g->cx) && std::isfinite(g->cy) && std::isfinite(g->hx) &&
         std::isfinite(g->hy);
}

// Mip-splatting's anti-aliasing factor for a surfel (docs/rasterizer.md): |det JA| /
// √det(JA (JA)ᵀ + σ² I), JA the (2,2) Jacobian of the splat's (u, v) → pixel map at its centre.
// Its columns come from the rows of M: JA[r][c] = (M_r[c] − (M_r[2] / z) M_w[c]) / z, z = M_w[2]
// (the centre's depth, K's last row being 0 0 1), r = u, v and c = u, v.
struct AntialiasTerms {
  double ju[2], jv[2];  // the rows of JA
  double det;           // det JA
  double a, b, c;       // JA (JA)ᵀ + σ² I = [[a, b], [b, c]]
  double factor;
};

DAMA_HOST_DEVICE inline AntialiasTerms antialias_terms(const SplatGeometry& g, double variance) {
  AntialiasTerms t;
  const double z = g.mw[2];
  const double u = g.mu[2] / z, v = g.mv[2] / z;
  for (int c = 0; c < 2; ++c) {
    t.ju[c] = (g.mu[c] - u * g.mw[c]) / z;
    t.jv[c] = (g.mv[c] - v * g.mw[c]) / z;
  }
  t.det = t.ju[0] * t.jv[1] - t.ju[1] * t.jv[0];
  t.a = t.ju[0] * t.ju[0] + t.ju[1] * t.ju[1] + variance;
  t.b = t.ju[0] * t.jv[0] + t.ju[1] * t.jv[1];
  t.c = t.jv[0] * t.jv[0] + t.jv[1] * t.jv[1] + variance;
  t.factor = std::fabs(t.det) / std::sqrt(t.a * t.c - t.b * t.b);
  return t;
}

// The opacity a splat is drawn with.
DAMA_HOST_DEVICE inline double drawn_opacity(const SplatGeometry& g, double opacity,
                                             const CameraParams& cam) {
  if (!(cam.antialias_variance > 0)) return opacity;
  return opacity * antialias_terms(g, cam.antialias_variance).factor;
}

// VJP of the factor: adds ∂factor · (∂/∂M_u, ∂/∂M_v, ∂/∂M_w) to dmu, dmv, dmw.
DAMA_HOST_DEVICE inline void antialias_factor_vjp(const SplatGeometry& g, const AntialiasTerms& t,
                                                  double dfactor, double* dmu, double* dmv,
                                                  double* dmw) {
  const double q = t.a * t.c - t.b * t.b;
  // factor = |det| q^(−1/2): ∂/∂det = sgn(det) q^(−1/2) (0 at det = 0), ∂/∂q = −factor / (2q).
  const double sgn = t.det > 0 ? 1.0 : (t.det < 0 ? -1.0 : 0.0);
  const double d_det = dfactor * sgn / std::sqrt(q);
  const double d_q = -dfactor * t.factor / (2 * q);
  // q = a c − b²: ∂a = c ∂q, ∂c = a ∂q, ∂b = −2b ∂q; a = |ju|² + σ², b = ju·jv, c = |jv|² + σ².
  const double da = t.c * d_q, db = -2 * t.b * d_q, dc = t.a * d_q;
  double dju[2], djv[2];
  dju[0] = d_det * t.jv[1] + 2 * da * t.ju[0] + db * t.jv[0];
  dju[1] = -d_det * t.jv[0] + 2 * da * t.ju[1] + db * t.jv[1];
  djv[0] = -d_det * t.ju[1] + 2 * dc * t.jv[0] + db * t.ju[0];
  djv[1] = d_det * t.ju[0] + 2 * dc * t.jv[1] + db * t.ju[1];
  // ju[c] = M_u[c] / z − M_u[2] M_w[c] / z², z = M_w[2] (likewise jv with M_v).
  const double z = g.mw[2];
  const double* rows[2] = {g.mu, g.mv};
  const double* grads[2] = {dju, djv};
  double* outs[2] = {dmu, dmv};
  for (int r = 0; r < 2; ++r) {
    const double* m = rows[r];
    const double* dj = grads[r];
    for (int c = 0; c < 2; ++c) {
      outs[r][c] += dj[c] / z;
      outs[r][2] -= dj[c] * g.mw[c] / (z * z);
      dmw[c] -= dj[c] * m[2] / (z * z);
      dmw[2] += dj[c] * (-m[c] / (z * z) + 2 * m[2] * g.mw[c] / (z * z * z));
    }
  }
}

// Inclusive range of pixel indices whose centres (index + 0.5) lie within centre ± half, clipped
// to [0, size − 1]. Returns false when empty.
DAMA_HOST_DEVICE inline bool pixel_range(double centre, double half, int size, int32_t* lo,
                                         int32_t* hi) {
  const double a = std::ceil(centre - half - 0.5);
  const double b = std::floor(centre + half - 0.5);
  const double a_clip = a > 0 ? a : 0;
  const double b_clip = b < size - 1 ? b : size - 1;
  if (!(a_clip <= b_clip)) return false;
  *lo = static_cast<int32_t>(a_clip);
  *hi = static_cast<int32_t>(b_clip);
  return true;
}

// Fills `out` for a splat that survived splat_geometry. Returns false when it cannot touch any
// pixel (opacity below 1/255, or a bounding box outside the image).
template <typename S>
DAMA_HOST_DEVICE inline bool project_splat(const SplatGeometry& g, double opacity,
                                           const CameraParams& cam, ProjectedSplat<S>* out) {
  if (!(opacity >= kMinAlpha)) return false;
  const double rx = (g.hx > kMinRadius ? g.hx : kMinRadius) + kBoxMargin;
  const double ry = (g.hy > kMinRadius ? g.hy : kMinRadius) + kBoxMargin;
  if (!pixel_range(g.cx, rx, cam.width, &out->rect[0], &out->rect[2])) return false;
  if (!pixel_range(g.cy, ry, cam.height, &out->rect[1], &out->rect[3])) return false;
  const S cx = static_cast<S>(g.cx);
  const S cy = static_cast<S>(g.cy);
  for (int k = 0; k < 3; ++k) {
    // hu0 uses the rounded centre so that hu0 + (x − cx) M_w equals x M_w − M_u exactly in reals.
    out->hu0[k] = static_cast<S>(static_cast<double>(cx) * g.mw[k] - g.mu[k]);
    out->hv0[k] = static_cast<S>(static_cast<double>(cy) * g.mw[k] - g.mv[k]);
    out->mw[k] = static_cast<S>(g.mw[k]);
    out->normal[k] = static_cast<S>(g.sign * g.tw[k]);
  }
  out->centre[0] = cx;
  out->centre[1] = cy;
  out->opacity = static_cast<S>(opacity);
  out->depth = static_cast<float>(g.depth);
  return true;
}

// Layout of one per-(tile, splat) gradient slot: partial sums over the tile's pixels.
struct Slot {
  static constexpr int kHu = 0;  // Σ ∂h_u (3)
  static constexpr int kHv = 3;  // Σ ∂h_v (3)
  static constexpr int kMw = 6;  // local part of ∂M_w: Σ dx ∂h_u + dy ∂h_v + ∂z (u, v, 1) (3)
  static constexpr int kCentre = 9;  // ∂c through the low-pass filter (2)
  static constexpr int kOpacity = 11;
  static constexpr int kNormal = 12;    // ∂n, world frame (3)
  static constexpr int kFeatures = 15;  // ∂features (C)
  DAMA_HOST_DEVICE static constexpr int size(int channels) { return kFeatures + channels; }
};

// Gradients of one splat's inputs from its summed slot (in double).
struct SplatGrads {
  double mean[3];
  double quat[4];
  double scale[2];
  double opacity;
};

// VJP of the projection and of drawn_opacity(): slot sums → ∂means, ∂quats, ∂scales,
// ∂opacities. `centre_used` is the (rounded) centre the per-pixel code used for its local
// coordinates; `opacity` the splat's opacity before drawn_opacity().
DAMA_HOST_DEVICE inline void splat_vjp(const SplatGeometry& g, const double* scale, double opacity,
                                       const double* centre_used, const double* slot,
                                       const CameraParams& cam, SplatGrads* out) {
  const double t[3] = {kCutoffSq, kCutoffSq, -1.0};
  const double gcx = slot[Slot::kCentre], gcy = slot[Slot::kCentre + 1];
  double dmu[3], dmv[3], dmw[3];
  for (int k = 0; k < 3; ++k) {
    const double tw_d = t[k] * g.mw[k] / g.d;
    dmu[k] = -slot[Slot::kHu + k] + gcx * tw_d;
    dmv[k] = -slot[Slot::kHv + k] + gcy * tw_d;
    dmw[k] = centre_used[0] * slot[Slot::kHu + k] + centre_used[1] * slot[Slot::kHv + k] +
             slot[Slot::kMw + k] + gcx * (t[k] * g.mu[k] / g.d - 2 * g.cx * tw_d) +
             gcy * (t[k] * g.mv[k] / g.d - 2 * g.cy * tw_d);
  }
  out->opacity = slot[Slot::kOpacity];
  if (cam.antialias_variance > 0) {
    const AntialiasTerms aa = antialias_terms(g, cam.antialias_variance);
    out->opacity = slot[Slot::kOpacity] * aa.factor;
    antialias_factor_vjp(g, aa, slot[Slot::kOpacity] * opacity, dmu, dmv, dmw);
  }
  // M = K X with X = [a_u | a_v | p_c]: ∂X[:, c] = Kᵀ (∂M_u[c], ∂M_v[c], ∂M_w[c]).
  const double* K = cam.K;
  const double* R = cam.R;
  double dX[3][3];  // dX[c] = ∂(column c)
  for (int c = 0; c < 3; ++c) {
    for (int s = 0; s < 3; ++s) dX[c][s] = K[s] * dmu[c] + K[3 + s] * dmv[c] + K[6 + s] * dmw[c];
  }
  // World-frame gradients: ∂(s_u t_u) = R_cᵀ ∂a_u, ∂p = R_cᵀ ∂p_c.
  double dsu_tu[3], dsv_tv[3];
  for (int s = 0; s < 3; ++s) {
    dsu_tu[s] = R[s] * dX[0][0] + R[3 + s] * dX[0][1] + R[6 + s] * dX[0][2];
    dsv_tv[s] = R[s] * dX[1][0] + R[3 + s] * dX[1][1] + R[6 + s] * dX[1][2];
    out->mean[s] = R[s] * dX[2][0] + R[3 + s] * dX[2][1] + R[6 + s] * dX[2][2];
  }
  out->scale[0] = dot3(g.tu, dsu_tu);
  out->scale[1] = dot3(g.tv, dsv_tv);
  double dtu[3], dtv[3], dtw[3];
  for (int s = 0; s < 3; ++s) {
    dtu[s] = scale[0] * dsu_tu[s];
    dtv[s] = scale[1] * dsv_tv[s];
    dtw[s] = g.sign * slot[Slot::kNormal + s];
  }
  double dqn[4];
  quat_axes_vjp(g.qn, dtu, dtv, dtw, dqn);
  // Through q̂ = q / |q|: ∂q = (∂q̂ − q̂ (q̂·∂q̂)) / |q|.
  const double proj = g.qn[0] * dqn[0] + g.qn[1] * dqn[1] + g.qn[2] * dqn[2] + g.qn[3] * dqn[3];
  for (int k = 0; k < 4; ++k) out->quat[k] = (dqn[k] - g.qn[k] * proj) / g.qnorm;
}

}  // namespace dama::render::cpu

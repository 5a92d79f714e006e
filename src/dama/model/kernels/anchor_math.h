#pragma once
// The anchored-to-world map of one Gaussian and its VJP, shared by the CPU loop and the CUDA
// kernel (model/fused_anchor.h is the autograd boundary, docs/reconstruction.md the math): plain
// C++ on raw arrays, in double whatever S is; __host__ __device__ under nvcc.
//
//   b = softmax(bary_logits), P = Σ b_k V_k, n = unit(Σ b_k N_k), f = the face normal;
//   n' = n, or unit(n + (e_min − n·f) f) where n·f < e_min (a folded face);
//   δ = δ_min + softplus(r) + δ_base (positive) or r + δ_base (signed);
//   mean = P + δ n' (lifted) or P (surface point); quat = q_face ⊗ unit(rot_rel).
// The surface (V, N, q_face, δ_min) and δ_base are constants: gradients reach bary_logits,
// offset_raw and rot_rel.
#include <cmath>
#include <cstdint>

#if defined(__CUDACC__)
#define DAMA_ANCHOR_HD __host__ __device__
#else
#define DAMA_ANCHOR_HD
#endif

namespace dama::model::kernels {

template <typename S>
struct AnchorInputs {
  const int64_t* face_id;   // (N)
  const S* bary_logits;     // (N,3)
  const S* offset_raw;      // (N), null when not lifted
  const S* offset_base;     // (N), or null (zeros)
  const S* rot_rel;         // (N,4) (w,x,y,z), null when not lifted
  const int64_t* faces;     // (F,3)
  const S* vertices;        // (V,3)
  const S* vertex_normals;  // (V,3), null when not lifted
  const S* face_quats;      // (F,4), null when not lifted
  const S* delta_min;       // (F), null when not lifted or signed
  int64_t count;            // N
  bool lifted;              // mean = P + δ n' (and quats); false: mean = P
  bool positive;            // δ = δ_min + softplus(r) + δ_base; false: r + δ_base
  double min_elevation;     // e_min
};

template <typename S>
struct AnchorOutputs {
  S* means;  // (N,3)
  S* quats;  // (N,4), lifted only
};

// Cotangents in, gradients out (each written for every Gaussian).
template <typename S>
struct AnchorGradients {
  const S* d_means;  // (N,3)
  const S* d_quats;  // (N,4), or null (zeros)
  S* bary_logits;    // (N,3)
  S* offset_raw;     // (N), lifted only
  S* rot_rel;        // (N,4), lifted only
};

// Everything the VJP needs of one Gaussian's forward.
struct AnchorState {
  double b[3];         // barycentrics
  double v[3][3];      // corner positions
  double nv[3][3];     // corner normals
  double n_raw[3];     // Σ b_k N_k
  double n_len;        // max(|n_raw|, 1e-12)
  bool n_clamped;      // |n_raw| ≤ 1e-12
  double n[3];         // unit(n_raw)
  double f[3];         // face normal
  bool tilted;         // n·f < e_min
  double m[3], m_len;  // n + (e_min − n·f) f and its clamped length (tilted only)
  bool m_clamped;
  double dir[3];    // n': the lift direction
  double offset;    // δ
  double r_hat[4];  // unit(rot_rel)
  double r_len;     // max(|rot_rel|, 1e-12)
  bool r_clamped;
  double q_face[4];
};

// max(|v|, 1e-12), as geometry::unit_vectors computes it; *clamped: |v| ≤ 1e-12.
DAMA_ANCHOR_HD inline double clamped_length(const double* v, int k, bool* clamped) {
  double s = 0;
  for (int i = 0; i < k; ++i) s += v[i] * v[i];
  *clamped = !(s > 1e-24);
  return std::sqrt(*clamped ? 1e-24 : s);
}

// VJP of v / max(|v|, 1e-12) at unit u = that quotient: (g − u (u·g)) / |v| where |v| > 1e-12.
DAMA_ANCHOR_HD inline void unit_vjp(const double* u, double len, bool clamped, const double* g,
                                    int k, double* out) {
  double proj = 0;
  for (int i = 0; i < k; ++i) proj += u[i] * g[i];
  if (clamped) proj = 0;
  for (int i = 0; i < k; ++i) out[i] = (g[i] - u[i] * proj) / len;
}

DAMA_ANCHOR_HD inline double softplus(double x) {  // torch's, threshold 20
  return x > 20 ? x : std::log1p(std::exp(x));
}

template <typename S>
DAMA_ANCHOR_HD inline void anchor_state(const AnchorInputs<S>& in, int64_t i, AnchorState* st) {
  const int64_t face = in.face_id[i];
  const S* l = in.bary_logits + 3 * i;
  double top = l[0];
  for (int k = 1; k < 3; ++k) top = double(l[k]) > top ? double(l[k]) : top;
  double e[3], sum = 0;
  for (int k = 0; k < 3; ++k) sum += (e[k] = std::exp(double(l[k]) - top));
  for (int k = 0; k < 3; ++k) {
    st->b[k] = e[k] / sum;
    const int64_t vid = in.faces[3 * face + k];
    for (int c = 0; c < 3; ++c) st->v[k][c] = in.vertices[3 * vid + c];
  }
  if (!in.lifted) return;
  for (int k = 0; k < 3; ++k) {
    const int64_t vid = in.faces[3 * face + k];
    for (int c = 0; c < 3; ++c) st->nv[k][c] = in.vertex_normals[3 * vid + c];
  }
  for (int c = 0; c < 3; ++c) {
    st->n_raw[c] = st->b[0] * st->nv[0][c] + st->b[1] * st->nv[1][c] + st->b[2] * st->nv[2][c];
  }
  st->n_len = clamped_length(st->n_raw, 3, &st->n_clamped);
  for (int c = 0; c < 3; ++c) st->n[c] = st->n_raw[c] / st->n_len;

  const S* qf = in.face_quats + 4 * face;
  for (int k = 0; k < 4; ++k) st->q_face[k] = qf[k];
  bool q_clamped;
  const double q_len = clamped_length(st->q_face, 4, &q_clamped);
  const double w = qf[0] / q_len, x = qf[1] / q_len, y = qf[2] / q_len, z = qf[3] / q_len;
  st->f[0] = 2 * (x * z + w * y);
  st->f[1] = 2 * (y * z - w * x);
  st->f[2] = 1 - 2 * (x * x + y * y);

  const double elevation = st->n[0] * st->f[0] + st->n[1] * st->f[1] + st->n[2] * st->f[2];
  st->tilted = elevation < in.min_elevation;
  if (st->tilted) {
    for (int c = 0; c < 3; ++c) st->m[c] = st->n[c] + (in.min_elevation - elevation) * st->f[c];
    st->m_len = clamped_length(st->m, 3, &st->m_clamped);
    for (int c = 0; c < 3; ++c) st->dir[c] = st->m[c] / st->m_len;
  } else {
    for (int c = 0; c < 3; ++c) st->dir[c] = st->n[c];
  }

  const double r = in.offset_raw[i], base = in.offset_base ? double(in.offset_base[i]) : 0.0;
  st->offset = in.positive ? double(in.delta_min[face]) + softplus(r) + base : r + base;

  const S* rr = in.rot_rel + 4 * i;
  double rot[4] = {rr[0], rr[1], rr[2], rr[3]};
  st->r_len = clamped_length(rot, 4, &st->r_clamped);
  for (int k = 0; k < 4; ++k) st->r_hat[k] = rot[k] / st->r_len;
}

// q = a ⊗ b as L(a) b.
DAMA_ANCHOR_HD inline void left_product_matrix(const double* a, double L[4][4]) {
  const double w = a[0], x = a[1], y = a[2], z = a[3];
  const double rows[4][4] = {{w, -x, -y, -z}, {x, w, -z, y}, {y, z, w, -x}, {z, -y, x, w}};
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) L[r][c] = rows[r][c];
  }
}

template <typename S>
DAMA_ANCHOR_HD inline void anchor_forward(const AnchorInputs<S>& in, int64_t i,
                                          const AnchorOutputs<S>& out) {
  AnchorState st;
  anchor_state(in, i, &st);
  for (int c = 0; c < 3; ++c) {
    double p = st.b[0] * st.v[0][c] + st.b[1] * st.v[1][c] + st.b[2] * st.v[2][c];
    if (in.lifted) p += st.offset * st.dir[c];
    out.means[3 * i + c] = static_cast<S>(p);
  }
  if (!in.lifted) return;
  double L[4][4];
  left_product_matrix(st.q_face, L);
  for (int r = 0; r < 4; ++r) {
    double q = 0;
    for (int c = 0; c < 4; ++c) q += L[r][c] * st.r_hat[c];
    out.quats[4 * i + r] = static_cast<S>(q);
  }
}

template <typename S>
DAMA_ANCHOR_HD inline void anchor_backward(const AnchorInputs<S>& in, int64_t i,
                                           const AnchorGradients<S>& grads) {
  AnchorState st;
  anchor_state(in, i, &st);
  double dm[3];
  for (int c = 0; c < 3; ++c) dm[c] = grads.d_means[3 * i + c];
  double db[3];  // ∂b_k = ∂P·V_k (+ ∂n_raw·N_k below); ∂P = ∂mean
  for (int k = 0; k < 3; ++k) db[k] = dm[0] * st.v[k][0] + dm[1] * st.v[k][1] + dm[2] * st.v[k][2];

  if (in.lifted) {
    // mean = P + δ n': ∂δ = ∂mean·n', ∂n' = δ ∂mean.
    const double d_offset = dm[0] * st.dir[0] + dm[1] * st.dir[1] + dm[2] * st.dir[2];
    const double r = in.offset_raw[i];
    grads.offset_raw[i] = static_cast<S>(
        in.positive ? (r > 20 ? d_offset : d_offset / (1 + std::exp(-r))) : d_offset);
    double d_dir[3], dn[3];
    for (int c = 0; c < 3; ++c) d_dir[c] = st.offset * dm[c];
    if (st.tilted) {
      // n' = unit(m), m = n + (e_min − n·f) f: ∂n = ∂m − f (f·∂m).
      double d_m[3];
      unit_vjp(st.dir, st.m_len, st.m_clamped, d_dir, 3, d_m);
      const double fd = st.f[0] * d_m[0] + st.f[1] * d_m[1] + st.f[2] * d_m[2];
      for (int c = 0; c < 3; ++c) dn[c] = d_m[c] - st.f[c] * fd;
    } else {
      for (int c = 0; c < 3; ++c) dn[c] = d_dir[c];
    }
    double dn_raw[3];
    unit_vjp(st.n, st.n_len, st.n_clamped, dn, 3, dn_raw);
    for (int k = 0; k < 3; ++k) {
      db[k] += dn_raw[0] * st.nv[k][0] + dn_raw[1] * st.nv[k][1] + dn_raw[2] * st.nv[k][2];
    }

    // quat = L(q_face) r̂: ∂r̂ = Lᵀ ∂quat.
    double L[4][4], dr_hat[4] = {0, 0, 0, 0}, dr[4];
    left_product_matrix(st.q_face, L);
    if (grads.d_quats) {
      for (int c = 0; c < 4; ++c) {
        for (int r4 = 0; r4 < 4; ++r4) dr_hat[c] += L[r4][c] * double(grads.d_quats[4 * i + r4]);
      }
    }
    unit_vjp(st.r_hat, st.r_len, st.r_clamped, dr_hat, 4, dr);
    for (int k = 0; k < 4; ++k) grads.rot_rel[4 * i + k] = static_cast<S>(dr[k]);
  }
  // Softmax: ∂l_k = b_k (∂b_k − Σ_j b_j ∂b_j).
  const double mean_db = st.b[0] * db[0] + st.b[1] * db[1] + st.b[2] * db[2];
  for (int k = 0; k < 3; ++k) {
    grads.bary_logits[3 * i + k] = static_cast<S>(st.b[k] * (db[k] - mean_db));
  }
}

}  // namespace dama::model::kernels

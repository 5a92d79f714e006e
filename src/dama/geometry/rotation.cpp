#include "dama/geometry/rotation.h"

#include <ATen/ATen.h>

#include "dama/geometry/small_vectors.h"

namespace dama::geometry {
namespace {

// (...,3) → (...,3,3) cross-product matrices [v]×.
at::Tensor skew(const at::Tensor& v) {
  const at::Tensor x = v.select(-1, 0), y = v.select(-1, 1), z = v.select(-1, 2);
  const at::Tensor o = at::zeros_like(x);
  return at::stack({o, -z, y, z, o, -x, -y, x, o}, -1).unflatten(-1, {3, 3});
}

at::Tensor comp(const at::Tensor& q, int64_t i) {
  return q.select(-1, i);
}

}  // namespace

at::Tensor axis_angle_to_matrix(const at::Tensor& axis_angle) {
  const at::Tensor t2 = (axis_angle * axis_angle).sum(-1, /*keepdim=*/true).unsqueeze(-1);
  const at::Tensor small = t2 < 1e-6;
  const at::Tensor t2_safe = at::where(small, at::ones_like(t2), t2);
  const at::Tensor t = at::sqrt(t2_safe);
  const at::Tensor a = at::where(small, 1.0 - t2 / 6.0, at::sin(t) / t);  // sinθ/θ
  const at::Tensor b =
      at::where(small, 0.5 - t2 / 24.0, (1.0 - at::cos(t)) / t2_safe);  // (1−cosθ)/θ²
  const at::Tensor k = skew(axis_angle);
  const at::Tensor eye = at::eye(3, axis_angle.options()).expand_as(k);
  return eye + a * k + b * at::matmul(k, k);
}

at::Tensor quat_to_matrix(const at::Tensor& quat) {
  const at::Tensor q = quat_normalize(quat);
  const at::Tensor w = comp(q, 0), x = comp(q, 1), y = comp(q, 2), z = comp(q, 3);
  return at::stack({1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)},
                   -1)
      .unflatten(-1, {3, 3});
}

at::Tensor matrix_to_quat(const at::Tensor& m) {
  auto e = [&](int64_t r, int64_t c) { return m.select(-2, r).select(-1, c); };
  const at::Tensor m00 = e(0, 0), m11 = e(1, 1), m22 = e(2, 2);
  const at::Tensor sq = at::stack(
      {1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22}, -1);
  const at::Tensor q_abs = at::sqrt(at::clamp_min(sq, 1e-12));
  // Four candidate quaternions, each accurate when its own |component| is the largest.
  const at::Tensor c0 =
      at::stack({sq.select(-1, 0), e(2, 1) - e(1, 2), e(0, 2) - e(2, 0), e(1, 0) - e(0, 1)}, -1);
  const at::Tensor c1 =
      at::stack({e(2, 1) - e(1, 2), sq.select(-1, 1), e(1, 0) + e(0, 1), e(0, 2) + e(2, 0)}, -1);
  const at::Tensor c2 =
      at::stack({e(0, 2) - e(2, 0), e(1, 0) + e(0, 1), sq.select(-1, 2), e(1, 2) + e(2, 1)}, -1);
  const at::Tensor c3 =
      at::stack({e(1, 0) - e(0, 1), e(2, 0) + e(0, 2), e(2, 1) + e(1, 2), sq.select(-1, 3)}, -1);
  const at::Tensor cands =
      at::stack({c0, c1, c2, c3}, -2) / (2.0 * at::clamp_min(q_abs, 0.1)).unsqueeze(-1);
  const at::Tensor best = q_abs.argmax(-1, /*keepdim=*/true);
  const at::Tensor onehot =
      at::zeros_like(q_abs).scatter_(-1, best, 1.0).unsqueeze(-1);  // (...,4,1)
  at::Tensor q = (cands * onehot).sum(-2);
  q = at::where(comp(q, 0).unsqueeze(-1) < 0, -q, q);
  return quat_normalize(q);
}

at::Tensor axis_angle_to_quat(const at::Tensor& axis_angle) {
  const at::Tensor t2 = (axis_angle * axis_angle).sum(-1, /*keepdim=*/true);
  const at::Tensor small = t2 < 1e-6;
  const at::Tensor t = at::sqrt(at::where(small, at::ones_like(t2), t2));
  const at::Tensor s = at::where(small, 0.5 - t2 / 48.0, at::sin(0.5 * t) / t);  // sin(θ/2)/θ
  const at::Tensor w = at::where(small, 1.0 - t2 / 8.0, at::cos(0.5 * t));
  return at::cat({w, s * axis_angle}, -1);
}

at::Tensor quat_to_axis_angle(const at::Tensor& quat) {
  at::Tensor q = quat_normalize(quat);
  q = at::where(comp(q, 0).unsqueeze(-1) < 0, -q, q);
  const at::Tensor xyz = q.narrow(-1, 1, 3);
  const at::Tensor w = q.narrow(-1, 0, 1);
  const at::Tensor s2 = (xyz * xyz).sum(-1, /*keepdim=*/true);
  const at::Tensor small = s2 < 1e-12;
  const at::Tensor s = at::sqrt(at::where(small, at::ones_like(s2), s2));
  const at::Tensor angle = 2.0 * at::atan2(s, w);
  const at::Tensor factor = at::where(small, 2.0 / at::clamp_min(w, 1e-12), angle / s);
  return factor * xyz;
}

at::Tensor matrix_to_axis_angle(const at::Tensor& matrix) {
  return quat_to_axis_angle(matrix_to_quat(matrix));
}

at::Tensor quat_multiply(const at::Tensor& a, const at::Tensor& b) {
  const at::Tensor aw = comp(a, 0), ax = comp(a, 1), ay = comp(a, 2), az = comp(a, 3);
  const at::Tensor bw = comp(b, 0), bx = comp(b, 1), by = comp(b, 2), bz = comp(b, 3);
  return at::stack({aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw},
                   -1);
}

at::Tensor quat_conjugate(const at::Tensor& q) {
  return at::cat({q.narrow(-1, 0, 1), -q.narrow(-1, 1, 3)}, -1);
}

at::Tensor quat_normalize(const at::Tensor& q) {
  return unit_vectors(q, 1e-12);
}

at::Tensor quat_rotate(const at::Tensor& quat, const at::Tensor& v) {
  const at::Tensor q = quat_normalize(quat);
  const auto uv_pair = at::broadcast_tensors({q.narrow(-1, 1, 3), v});
  const at::Tensor& u = uv_pair[0];
  const at::Tensor& vb = uv_pair[1];
  const at::Tensor w = q.narrow(-1, 0, 1);
  const at::Tensor uv = at::cross(u, vb, -1);
  const at::Tensor uuv = at::cross(u, uv, -1);
  return vb + 2.0 * (w * uv + uuv);
}

at::Tensor quat_slerp(const at::Tensor& a_in, const at::Tensor& b_in, const at::Tensor& t_in) {
  const at::Tensor a = quat_normalize(a_in);
  at::Tensor b = quat_normalize(b_in);
  at::Tensor d = (a * b).sum(-1, /*keepdim=*/true);
  b = at::where(d < 0, -b, b);
  d = d.abs().clamp_max(1.0);
  const at::Tensor& t = t_in;
  const at::Tensor near = d > 0.9995;
  const at::Tensor theta = at::acos(at::where(near, at::zeros_like(d), d));
  const at::Tensor sin_theta = at::where(near, at::ones_like(d), at::sin(theta));
  const at::Tensor wa = at::where(near, 1.0 - t, at::sin((1.0 - t) * theta) / sin_theta);
  const at::Tensor wb = at::where(near, t * at::ones_like(d), at::sin(t * theta) / sin_theta);
  return quat_normalize(wa * a + wb * b);
}

at::Tensor make_rigid(const at::Tensor& rotation, const at::Tensor& translation) {
  at::Tensor top = at::cat({rotation, translation.unsqueeze(-1)}, -1);  // (...,3,4)
  at::Tensor bottom = at::zeros_like(top.narrow(-2, 0, 1));
  bottom.select(-1, 3).fill_(1.0);
  return at::cat({top, bottom}, -2);
}

}  // namespace dama::geometry

#include "dama/body/builtin_figure.h"

#include <algorithm>
#include <cmath>

namespace dama::body::figure {
namespace {

constexpr double kCutoff = 0.1;  // primitives farther than this cannot touch the blended surface
constexpr double kFar = 1.0;     // value given to culled primitives

double smin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - 0.25 * h * h * k;
}
double smax(double a, double b, double k) {
  return -smin(-a, -b, k);
}

double ellipsoid(Vec3 p, Vec3 c, Vec3 r) {
  const Vec3 d = p - c;
  const Vec3 q{d.x / r.x, d.y / r.y, d.z / r.z};
  const Vec3 q2{q.x / r.x, q.y / r.y, q.z / r.z};
  const double k0 = norm(q), k1 = norm(q2);
  if (k1 < 1e-12) return -std::min({r.x, r.y, r.z});
  return k0 * (k0 - 1.0) / k1;
}

// Exact distance to a round cone (a sphere-swept cone between spheres (a, ra), (b, rb)).
double round_cone(Vec3 p, Vec3 a, Vec3 b, double r1, double r2) {
  const Vec3 ba = b - a;
  const double l2 = dot(ba, ba);
  const double rr = r1 - r2;
  const double a2 = l2 - rr * rr;
  const double il2 = 1.0 / l2;
  const Vec3 pa = p - a;
  const double y = dot(pa, ba);
  const double z = y - l2;
  const Vec3 xv = l2 * pa - y * ba;
  const double x2 = dot(xv, xv);
  const double y2 = y * y * l2;
  const double z2 = z * z * l2;
  const double k = (rr > 0 ? 1.0 : rr < 0 ? -1.0 : 0.0) * rr * rr * x2;
  if ((z > 0 ? 1.0 : z < 0 ? -1.0 : 0.0) * a2 * z2 > k) return std::sqrt(x2 + z2) * il2 - r2;
  if ((y > 0 ? 1.0 : y < 0 ? -1.0 : 0.0) * a2 * y2 < k) return std::sqrt(x2 + y2) * il2 - r1;
  return (std::sqrt(x2 * a2 * il2) + y * rr) * il2 - r1;
}

Vec3 mirror(Vec3 p) {
  return {-p.x, p.y, p.z};
}

// Left joints → right joints (x mirrored); centre joints map to themselves.
int mirror_joint(int j) {
  switch (j) {
    case kLeftHip:
      return kRightHip;
    case kLeftKnee:
      return kRightKnee;
    case kLeftAnkle:
      return kRightAnkle;
    case kLeftFoot:
      return kRightFoot;
    case kLeftCollar:
      return kRightCollar;
    case kLeftShoulder:
      return kRightShoulder;
    case kLeftElbow:
      return kRightElbow;
    case kLeftWrist:
      return kRightWrist;
    case kLeftEye:
      return kRightEye;
    default:
      break;
  }
  if (j >= kLeftHandFirst && j < kRightHandFirst) return j + 15;
  return j;
}

int mirror_group(int g) {
  switch (g) {
    case kArmL:
      return kArmR;
    case kHandL:
      return kHandR;
    case kFingersL:
      return kFingersR;
    case kLegL:
      return kLegR;
    case kFootL:
      return kFootR;
    default:
      return g;
  }
}

}  // namespace

Figure::Figure() {
  auto& J = joints_;
  // ---- skeleton (metres, y up, facing +z), close to SMPL-X's neutral template -------------
  J[kPelvis] = {0.0, -0.355, 0.005};
  J[kSpine1] = {0.0, -0.245, -0.020};
  J[kSpine2] = {0.0, -0.110, -0.010};
  J[kSpine3] = {0.0, -0.055, 0.005};
  J[kNeck] = {0.0, 0.170, -0.025};
  J[kHead] = {0.0, 0.245, 0.005};
  J[kJaw] = {0.0, 0.262, 0.020};
  J[kLeftEye] = {0.032, 0.335, 0.085};
  J[kLeftHip] = {0.062, -0.445, -0.005};
  J[kLeftKnee] = {0.100, -0.825, 0.005};
  J[kLeftAnkle] = {0.085, -1.205, -0.040};
  J[kLeftFoot] = {0.110, -1.250, 0.085};
  J[kLeftCollar] = {0.072, 0.090, -0.015};
  J[kLeftShoulder] = {0.178, 0.110, -0.025};
  J[kLeftElbow] = {0.435, 0.090, -0.035};
  J[kLeftWrist] = {0.690, 0.085, -0.030};
  const Vec3 W = J[kLeftWrist];
  // Fingers of the left hand (palm down, fingers along +x, thumb towards +z).
  struct FingerSpec {
    Finger finger;
    double knuckle_x, knuckle_z, l1, l2, l3, radius;
  };
  // Neighbouring fingers overlap by at least 1 mm all along their length, so the four of them
  // fuse into one mitten without tunnels between them.
  const FingerSpec fingers[4] = {{kIndex, 0.088, 0.024, 0.040, 0.024, 0.021, 0.0110},
                                 {kMiddle, 0.092, 0.004, 0.044, 0.027, 0.022, 0.0112},
                                 {kRing, 0.088, -0.015, 0.041, 0.025, 0.021, 0.0106},
                                 {kPinky, 0.080, -0.032, 0.032, 0.019, 0.019, 0.0094}};
  Vec3 finger_tip[4];
  for (int i = 0; i < 4; ++i) {
    const FingerSpec& f = fingers[i];
    const Vec3 k1 = W + Vec3{f.knuckle_x, -0.004, f.knuckle_z};
    J[finger_joint(true, f.finger, 0)] = k1;
    J[finger_joint(true, f.finger, 1)] = k1 + Vec3{f.l1, 0, 0};
    J[finger_joint(true, f.finger, 2)] = k1 + Vec3{f.l1 + f.l2, 0, 0};
    finger_tip[i] = k1 + Vec3{f.l1 + f.l2 + f.l3, 0, 0};
  }
  const Vec3 t1 = W + Vec3{0.022, -0.012, 0.020};
  const Vec3 t2 = t1 + 0.036 * geometry::normalized(Vec3{0.55, -0.25, 0.80});
  const Vec3 t3 = t2 + 0.030 * geometry::normalized(Vec3{0.70, -0.15, 0.70});
  const Vec3 thumb_tip = t3 + 0.024 * geometry::normalized(Vec3{0.80, -0.10, 0.55});
  J[finger_joint(true, kThumb, 0)] = t1;
  J[finger_joint(true, kThumb, 1)] = t2;
  J[finger_joint(true, kThumb, 2)] = t3;
  for (int j = 0; j < kNumJoints; ++j) {
    const int m = mirror_joint(j);
    if (m != j) J[m] = mirror(J[j]);
  }
  sole_y_ = -1.268;

  // ---- primitives ---------------------------------------------------------------------------
  auto ell = [&](Vec3 c, Vec3 r, int bone, int group, double sizing = 1.0) {
    Primitive p;
    p.kind = Primitive::kEllipsoid;
    p.a = c;
    p.radii = r;
    p.bone = bone;
    p.group = group;
    p.sizing = sizing;
    prims_.push_back(p);
  };
  auto cone = [&](Vec3 a, Vec3 b, double ra, double rb, int bone, int group, double sizing = 1.0) {
    Primitive p;
    p.kind = Primitive::kRoundCone;
    p.a = a;
    p.b = b;
    p.ra = ra;
    p.rb = rb;
    p.bone = bone;
    p.group = group;
    p.sizing = sizing;
    prims_.push_back(p);
  };
  // Centre line.
  ell({0, 0.040, -0.020}, {0.160, 0.100, 0.105}, kSpine3, kTorso);   // upper chest
  ell({0, -0.060, -0.005}, {0.145, 0.110, 0.108}, kSpine2, kTorso);  // lower chest
  ell({0, -0.180, 0.000}, {0.128, 0.100, 0.098}, kSpine1, kTorso);   // waist
  ell({0, -0.330, -0.010}, {0.160, 0.110, 0.112}, kPelvis, kTorso);  // pelvis
  cone({0, 0.150, -0.025}, {0, 0.290, -0.010}, 0.058, 0.052, kNeck, kNeckHead, 0.8);
  ell({0, 0.345, 0.010}, {0.076, 0.105, 0.095}, kHead, kNeckHead, 0.8);     // cranium
  ell({0, 0.268, 0.045}, {0.052, 0.040, 0.055}, kJaw, kNeckHead, 0.7);      // chin and jaw
  ell({0, 0.318, 0.100}, {0.014, 0.022, 0.020}, kHead, kFaceDetail, 0.45);  // nose
  const size_t first_sided = prims_.size();
  // Left side (mirrored below).
  ell({0.062, -0.420, -0.055}, {0.080, 0.090, 0.075}, kPelvis, kTorso);  // buttock
  ell({0.072, 0.015, 0.055}, {0.070, 0.060, 0.045}, kSpine3, kTorso);    // chest muscle
  cone({0.0, 0.130, -0.035}, {0.150, 0.110, -0.030}, 0.055, 0.045, kLeftCollar, kTorso);
  ell({0.077, 0.335, -0.005}, {0.010, 0.028, 0.018}, kHead, kFaceDetail, 0.45);  // ear
  ell(J[kLeftShoulder] + Vec3{0.005, 0, 0}, {0.048, 0.052, 0.052}, kLeftShoulder, kArmL);
  cone(J[kLeftShoulder], J[kLeftElbow], 0.047, 0.038, kLeftShoulder, kArmL);
  cone(J[kLeftElbow], W, 0.038, 0.027, kLeftElbow, kArmL, 0.8);
  ell(W + Vec3{0.048, -0.004, -0.004}, {0.050, 0.0155, 0.043}, kLeftWrist, kHandL, 0.45);
  cone(t1, t2, 0.0155, 0.0125, finger_joint(true, kThumb, 0), kHandL, 0.45);
  cone(t2, t3, 0.0125, 0.011, finger_joint(true, kThumb, 1), kHandL, 0.45);
  cone(t3, thumb_tip, 0.011, 0.0095, finger_joint(true, kThumb, 2), kHandL, 0.45);
  for (int i = 0; i < 4; ++i) {
    const FingerSpec& f = fingers[i];
    const Vec3 k1 = J[finger_joint(true, f.finger, 0)];
    const Vec3 k2 = J[finger_joint(true, f.finger, 1)];
    const Vec3 k3 = J[finger_joint(true, f.finger, 2)];
    const double r_end = 0.93 * f.radius;
    cone(k1 - Vec3{0.018, 0, 0}, k2, f.radius, 0.98 * f.radius, finger_joint(true, f.finger, 0),
         kFingersL, 0.45);
    cone(k2, k3, 0.98 * f.radius, 0.96 * f.radius, finger_joint(true, f.finger, 1), kFingersL,
         0.45);
    cone(k3, finger_tip[i] - Vec3{r_end, 0, 0}, 0.96 * f.radius, r_end,
         finger_joint(true, f.finger, 2), kFingersL, 0.45);
  }
  cone(J[kLeftHip] + Vec3{0.008, 0.035, 0.0}, J[kLeftKnee], 0.088, 0.056, kLeftHip, kLegL);
  ell(J[kLeftKnee] + Vec3{0, 0, 0.008}, {0.050, 0.055, 0.050}, kLeftKnee, kLegL);
  cone(J[kLeftKnee], J[kLeftAnkle], 0.052, 0.034, kLeftKnee, kLegL);
  ell(J[kLeftKnee] + 0.38 * (J[kLeftAnkle] - J[kLeftKnee]) + Vec3{0, 0, -0.018},
      {0.047, 0.105, 0.048}, kLeftKnee, kLegL);  // calf
  ell(J[kLeftAnkle], {0.036, 0.040, 0.036}, kLeftAnkle, kFootL, 0.7);
  ell(J[kLeftAnkle] + Vec3{0, -0.033, -0.030}, {0.033, 0.035, 0.045}, kLeftAnkle, kFootL, 0.7);
  ell({0.092, -1.238, 0.040}, {0.043, 0.030, 0.095}, kLeftAnkle, kFootL, 0.7);  // foot body
  ell({0.100, -1.250, 0.135}, {0.045, 0.020, 0.045}, kLeftFoot, kFootL, 0.7);   // toes
  const size_t last_sided = prims_.size();
  for (size_t i = first_sided; i < last_sided; ++i) {
    Primitive p = prims_[i];
    p.a = mirror(p.a);
    p.b = mirror(p.b);
    p.bone = mirror_joint(p.bone);
    p.group = mirror_group(p.group);
    prims_.push_back(p);
  }
  for (size_t i = 0; i < prims_.size(); ++i) {
    Primitive& p = prims_[i];
    if (p.kind == Primitive::kEllipsoid) {
      p.bound_centre = p.a;
      p.bound_radius = std::max({p.radii.x, p.radii.y, p.radii.z});
    } else {
      p.bound_centre = 0.5 * (p.a + p.b);
      p.bound_radius = 0.5 * norm(p.b - p.a) + std::max(p.ra, p.rb);
    }
    members_[p.group].push_back(static_cast<int>(i));
  }
}

geometry::Box3 Figure::bounds() const {
  geometry::Box3 box;
  for (const auto& p : prims_) {
    const Vec3 r{p.bound_radius + 0.03, p.bound_radius + 0.03, p.bound_radius + 0.03};
    box.grow(p.bound_centre - r);
    box.grow(p.bound_centre + r);
  }
  box.lo.y = std::max(box.lo.y, sole_y_ - 0.03);
  return box;
}

void Figure::evaluate(Vec3 p, const std::vector<int>& candidates, double* v) const {
  for (int i : candidates) {
    const Primitive& q = prims_[i];
    v[i] = q.kind == Primitive::kEllipsoid ? ellipsoid(p, q.a, q.radii)
                                           : round_cone(p, q.a, q.b, q.ra, q.rb);
  }
}

double Figure::compose(const double* v) const {
  // Within a group: a chain of smooth minima. Between groups: a fixed tree, so that e.g. the
  // two thighs blend with the pelvis but barely with each other.
  auto group = [&](int g, double k) {
    double acc = kFar;
    for (int i : members_[g]) acc = smin(acc, v[i], k);
    return acc;
  };
  const double torso = group(kTorso, 0.05);
  const double head = smin(group(kNeckHead, 0.025), group(kFaceDetail, 0.006), 0.008);
  auto arm = [&](int a, int h, int f) {
    return smin(smin(group(a, 0.02), group(h, 0.012), 0.015), group(f, 0.004), 0.006);
  };
  auto leg = [&](int l, int f) { return smin(group(l, 0.03), group(f, 0.02), 0.02); };
  const double legs = smin(leg(kLegL, kFootL), leg(kLegR, kFootR), 0.006);
  double body = smin(torso, legs, 0.05);
  body = smin(body, arm(kArmL, kHandL, kFingersL), 0.03);
  body = smin(body, arm(kArmR, kHandR, kFingersR), 0.03);
  return smin(body, head, 0.03);
}

std::vector<int> Figure::candidates_near(const geometry::Box3& box) const {
  std::vector<int> out;
  for (size_t i = 0; i < prims_.size(); ++i) {
    const double reach = prims_[i].bound_radius + kCutoff;
    if (box.distance_sq(prims_[i].bound_centre) <= reach * reach)
      out.push_back(static_cast<int>(i));
  }
  return out;
}

double Figure::value(Vec3 p) const {
  double out = 0;
  const double xyz[3] = {p.x, p.y, p.z};
  values(xyz, 1, &out);
  return out;
}

void Figure::values(const double* xyz, int64_t n, double* out) const {
  geometry::Box3 box;
  for (int64_t i = 0; i < n; ++i) box.grow(Vec3{xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]});
  const std::vector<int> cand = candidates_near(box);
  std::vector<double> v(prims_.size(), kFar);
  for (int64_t i = 0; i < n; ++i) {
    const Vec3 p{xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
    evaluate(p, cand, v.data());
    // Rounded sole: intersect the feet with the half-space above the floor (after blending).
    out[i] = smax(compose(v.data()), sole_y_ - p.y, 0.008);
  }
}

double Figure::value_with(Vec3 p, const std::vector<int>& candidates,
                          std::vector<double>& scratch) const {
  scratch.assign(prims_.size(), kFar);
  evaluate(p, candidates, scratch.data());
  return smax(compose(scratch.data()), sole_y_ - p.y, 0.008);
}

Vec3 Figure::gradient_with(Vec3 p, const std::vector<int>& candidates,
                           std::vector<double>& scratch) const {
  const double e = 1e-5;
  const Vec3 d[3] = {{e, 0, 0}, {0, e, 0}, {0, 0, e}};
  double g[3];
  for (int k = 0; k < 3; ++k) {
    g[k] = (value_with(p + d[k], candidates, scratch) - value_with(p - d[k], candidates, scratch)) /
           (2 * e);
  }
  return {g[0], g[1], g[2]};
}

Vec3 Figure::gradient(Vec3 p) const {
  geometry::Box3 box;
  box.grow(p);
  std::vector<double> scratch;
  return gradient_with(p, candidates_near(box), scratch);
}

Vec3 Figure::project(Vec3 p) const {
  // Candidates for a neighbourhood of p: Newton steps from a mesh vertex are short.
  geometry::Box3 box;
  box.grow(p - Vec3{0.03, 0.03, 0.03});
  box.grow(p + Vec3{0.03, 0.03, 0.03});
  const std::vector<int> cand = candidates_near(box);
  std::vector<double> scratch;
  const Vec3 start = p;
  for (int it = 0; it < 5; ++it) {
    const double f = value_with(p, cand, scratch);
    if (std::abs(f) < 1e-8) break;
    const Vec3 g = gradient_with(p, cand, scratch);
    const double g2 = dot(g, g);
    if (!(g2 > 1e-12)) break;
    p = p - (f / g2) * g;
  }
  return norm(p - start) < 0.03 ? p : start;
}

void Figure::primitive_values(Vec3 p, std::vector<double>& out) const {
  out.assign(prims_.size(), kFar);
  std::vector<int> all(prims_.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  evaluate(p, all, out.data());
}

double Figure::sizing(Vec3 p) const {
  std::vector<double> v;
  primitive_values(p, v);
  const double vmin = *std::min_element(v.begin(), v.end());
  double num = 0, den = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    const double w = std::exp(-(v[i] - vmin) / 0.015);
    num += w * prims_[i].sizing;
    den += w;
  }
  return num / den;
}

}  // namespace dama::body::figure

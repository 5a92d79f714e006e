#pragma once
// The implicit surface behind the built-in body: ellipsoids and round cones attached to the
// bones of SMPL-X's skeleton, blended with smooth minima. Plain C++, double precision.
// Internal to the built-in body (builtin.cpp); exposed for its tests.
#include <array>
#include <cstdint>
#include <vector>

#include "dama/body/skeleton.h"
#include "dama/geometry/bvh.h"
#include "dama/geometry/vec.h"

namespace dama::body::figure {

using geometry::Vec3;

// Blend groups, combined in a fixed tree (see Figure::compose).
enum Group : int {
  kTorso,
  kNeckHead,
  kFaceDetail,
  kArmL,
  kArmR,
  kHandL,
  kHandR,
  kFingersL,
  kFingersR,
  kLegL,
  kLegR,
  kFootL,
  kFootR,
  kNumGroups
};

struct Primitive {
  enum Kind { kEllipsoid, kRoundCone } kind = kEllipsoid;
  Vec3 a, b;              // round cone: axis end points
  double ra = 0, rb = 0;  // round cone: radii at a and b
  Vec3 radii;             // ellipsoid: semi-axes along x, y, z (centre in a)
  int bone = 0;           // joint whose transform carries it
  int group = kTorso;
  double sizing = 1.0;  // relative target edge length of the mesh near it
  Vec3 bound_centre;    // bounding sphere
  double bound_radius = 0;
};

class Figure {
 public:
  Figure();  // the neutral adult: joints and primitives

  const std::array<Vec3, kNumJoints>& joints() const { return joints_; }
  const std::vector<Primitive>& primitives() const { return prims_; }
  geometry::Box3 bounds() const;  // a box containing the whole surface with margin

  // Implicit function (negative inside), approximately a distance near the surface.
  double value(Vec3 p) const;
  void values(const double* xyz, int64_t n, double* out) const;  // batch, culled once
  Vec3 gradient(Vec3 p) const;                                   // central differences
  Vec3 project(Vec3 p) const;                                    // Newton steps onto the zero set
  // Raw per-primitive values at p (no blending); out has primitives().size() entries.
  void primitive_values(Vec3 p, std::vector<double>& out) const;
  // Relative target edge length at p (blend of nearby primitives' sizing).
  double sizing(Vec3 p) const;
  double sole_height() const { return sole_y_; }

 private:
  double compose(const double* prim_values) const;
  double value_with(Vec3 p, const std::vector<int>& candidates, std::vector<double>& scratch) const;
  Vec3 gradient_with(Vec3 p, const std::vector<int>& candidates,
                     std::vector<double>& scratch) const;
  void evaluate(Vec3 p, const std::vector<int>& candidates, double* prim_values) const;
  std::vector<int> candidates_near(const geometry::Box3& box) const;

  std::array<Vec3, kNumJoints> joints_{};
  std::vector<Primitive> prims_;
  std::array<std::vector<int>, kNumGroups> members_;
  double sole_y_ = 0;
};

}  // namespace dama::body::figure

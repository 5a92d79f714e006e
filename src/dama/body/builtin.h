#pragma once
// The built-in body: a procedural, deterministic, watertight adult human on SMPL-X's skeleton
// and in SMPL-X's canonical space (metres, y up, facing +z, arms out), free to ship.
//
// The surface is the zero set of blended ellipsoids and round cones along the bones, meshed
// once (marching tetrahedra, then isotropic remeshing projected onto the exact surface).
// Shape parameters move the vertices of that one template linearly (blend shapes), so every
// built-in body of a given face count has the same topology and face ids.
//
// Shape parameters (the model's betas):
//   β0 height:          +1 = 10 cm taller (uniform scale about the floor below the pelvis)
//   β1 girth:           +1 = torso and limbs 10 % thicker about their bones
//   β2 shoulder width:  +1 = shoulders 5 cm further apart (arms move with them)
//   β3 hip width:       +1 = hips 5 cm further apart (legs move with them)
// Sensible values lie in [−2, 2]; betas beyond the fourth are ignored (with a warning when
// non-zero, e.g. SMPL-X betas). The 22 body joints drive the surface; the jaw moves the chin;
// the mitten fingers follow their finger joints (the four fingers are fused, the thumb is
// free); the eye joints exist and accept poses but carry no geometry.
#include <cstdint>

#include "dama/body/body_model.h"

namespace dama::body {

constexpr int64_t kBuiltinNumBetas = 4;

struct BuiltinOptions {
  int64_t target_faces = 30000;  // approximate face count of the template (±15 %)
  bool use_cache = true;         // false: generate afresh (for tests of determinism)
};

// Generated on first use (about 5 s of CPU) and cached for the process and on disk (see
// builtin_cache.h: $DAMA_CACHE_DIR, else $XDG_CACHE_HOME/dama or ~/.cache/dama).
BodyModel make_builtin_body(const BuiltinOptions& options = {});

// Betas for the built-in body from physical quantities: stature in metres (the neutral body is
// about 1.72 m), girth as a factor (1 = neutral), and shoulder / hip width changes in metres.
at::Tensor builtin_betas(double stature_m, double girth = 1.0, double shoulder_delta_m = 0.0,
                         double hip_delta_m = 0.0);
// Stature of the neutral built-in body (floor to crown), metres.
double builtin_neutral_stature();

}  // namespace dama::body

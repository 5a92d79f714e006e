#pragma once
// δ_min keeps a Gaussian outside the body next to its own face; a large offset can still carry
// it into another body part (a sleeve's inner side lifted into the torso, one thigh's garment
// into the other). This lowers such Gaussians along their own normal rays until they are outside
// the body under both readings of penetration: the paper's (nearest coarse face centre, along
// that face's normal) and the exact signed distance to the coarse body.
#include <ATen/core/Tensor.h>

#include "dama/model/anchored.h"

namespace dama::model {

// Signed clearance (N) float64 of points (N,3): the smaller of the two readings (negative:
// inside). coarse_vertices (Vc,3), coarse_faces (Fc,3).
at::Tensor body_clearance(const at::Tensor& points, const at::Tensor& coarse_vertices,
                          const at::Tensor& coarse_faces);

// Clearance below which a Gaussian counts as inside (20 µm, as δ_min's margin).
constexpr double kClearanceMargin = 2e-5;

// Positive offsets: halves the free part of the offset (above δ_min and the stacking base) of
// every Gaussian whose clearance is below `margin`, up to `rounds` times, then drops it to
// softplus(−10). Keeps everything else. Returns how many Gaussians were lowered. In place.
// (Signed and free parameterisations are left alone: their penetration is the ablation's point.)
std::int64_t lower_into_clearance(AnchoredGaussians& g, const AnchorSurface& surface,
                                  const at::Tensor& coarse_vertices, const at::Tensor& coarse_faces,
                                  double margin = kClearanceMargin, int rounds = 12);

// Positive offsets: removes the Gaussians whose clearance is below `margin` (call it after
// lower_into_clearance, when only those whose anchor point itself lies inside another body part
// are left: a fold of the posed body that presses two surfaces into each other, such as the
// crotch of a fit whose thighs overlap; no positive offset lifts them out). Returns how many.
std::int64_t drop_inside_the_body(AnchoredGaussians& g, const AnchorSurface& surface,
                                  const at::Tensor& coarse_vertices, const at::Tensor& coarse_faces,
                                  double margin = kClearanceMargin);

// Positive offsets: halves the free part of the offset (softplus(raw)) of every Gaussian anchored
// on a face where `faces` ((F) bool over anchor faces) is true. Returns how many. In place.
std::int64_t halve_offsets_on_faces(AnchoredGaussians& g, const at::Tensor& faces);

}  // namespace dama::model

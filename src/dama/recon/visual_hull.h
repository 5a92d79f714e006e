#pragma once
// How far a garment can stand off the body, read from the training masks: the visual hull of
// the subject (points that no training view sees as background) is an outer bound of every
// layer, tight where the views surround a limb. Used to start stage 3's offsets near their
// surface instead of on the body.
#include <ATen/core/Tensor.h>

#include "dama/geometry/mesh_distance.h"
#include "dama/recon/training_data.h"

namespace dama::recon {

struct HullRayOptions {
  double max_height = 0.08;  // m, longest ray examined
  double step = 0.001;       // m
};

// For rays origins + t·directions (M,3) starting on the body along its normals: the largest t
// (a multiple of `step`, at most max_height) such that every sample up to it lies inside the
// foreground hull of the training masks (bilinear foreground coverage ≥ 0.5 in every view that
// sees the point inside its image) and the distance to the body has not started to decrease (the
// ray has not passed the middle between this body part and another). (M) float32.
at::Tensor hull_heights(const std::vector<View>& views, const at::Tensor& origins,
                        const at::Tensor& directions, const geometry::MeshDistance& body,
                        const HullRayOptions& options = {});

// Whether each point (P,3) lies inside the foreground hull of `views`: (P) bool.
at::Tensor inside_foreground_hull(const std::vector<View>& views, const at::Tensor& points);

}  // namespace dama::recon

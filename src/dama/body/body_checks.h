#pragma once
// Deformation checks for skinned bodies: how a joint bend changes the local volume and
// whether faces flip or cross each other.
#include <ATen/core/Tensor.h>

#include <string>

#include "dama/body/body_model.h"

namespace dama::body {

struct BendCheck {
  std::string joint;
  double angle_deg = 0;
  // Volume of the cones from the joint to the faces whose rest centroid lies within `radius`
  // of it, posed over rest (1 = preserved). Rigid parts keep their cones, so this measures the
  // deformation around the joint.
  double local_volume_ratio = 1;
  int64_t faces_in_region = 0;
  // Faces whose posed normal points against their rest normal carried by the face's blended
  // skinning rotation.
  int64_t flipped_faces = 0;
  int64_t self_intersections = 0;  // face pairs of the posed mesh that cross
};

// Poses `model` (zero shape) with only `joint` rotated by axis_angle (3) and measures.
BendCheck check_bend(const BodyModel& model, int64_t joint, const at::Tensor& axis_angle,
                     double radius = 0.08);

}  // namespace dama::body

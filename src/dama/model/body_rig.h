#pragma once
// The body the Gaussians are anchored to: a body model, its subdivided copy (the anchor mesh)
// and what δ_min needs; posing it yields the AnchorSurface that AnchoredGaussians live on.
#include <string>

#include "dama/body/body_model.h"
#include "dama/model/anchored.h"
#include "dama/model/min_offset.h"

namespace dama::model {

struct BodyRig {
  body::BodyModel coarse;  // the fitted body model as given (the penetration metric's mesh)
  body::BodyModel fine;    // `subdivide` midpoint levels of it: one anchor face per fine face
  int subdivide = 0;
  OffsetBoundTopology offset_topology;
  at::Tensor fine_to_coarse;  // (Ff) int64
};

BodyRig make_body_rig(const body::BodyModel& model, int subdivide);

struct PosedRig {
  AnchorSurface surface;         // fine mesh, posed, with δ_min
  at::Tensor coarse_vertices;    // (Vc,3) float32 posed coarse body (= the first Vc fine vertices)
  at::Tensor coarse_faces;       // (Fc,3) int64 its faces (the penetration metrics' mesh)
  at::Tensor face_half_extents;  // (Ff,2) body-Gaussian scales covering each fine face
  at::Tensor joint_transforms;   // (J,4,4)
};

// Poses the rig; δ_min is computed on the posed mesh (it depends on the pose).
PosedRig pose_rig(const BodyRig& rig, const body::BodyParams& params);

// Surface quantities of an already posed fine mesh (vertices (Vf,3)); coarse_vertices (Vc,3).
PosedRig surface_from_vertices(const BodyRig& rig, const at::Tensor& fine_vertices,
                               const at::Tensor& coarse_vertices);

}  // namespace dama::model

#include "dama/model/body_rig.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include "dama/geometry/trimesh.h"

namespace dama::model {

BodyRig make_body_rig(const body::BodyModel& model, int subdivide) {
  BodyRig rig{model, subdivide > 0 ? model.subdivided(subdivide) : model, subdivide, {}, {}};
  const auto& parent = rig.fine.data().face_parent;
  rig.fine_to_coarse = subdivide > 0 && parent.defined() ? parent.to(at::kLong).contiguous()
                                                         : at::arange(model.num_faces(), at::kLong);
  rig.offset_topology =
      make_offset_bound_topology(model.faces(), rig.fine.faces(), rig.fine_to_coarse);
  return rig;
}

PosedRig surface_from_vertices(const BodyRig& rig, const at::Tensor& fine_vertices,
                               const at::Tensor& coarse_vertices) {
  const auto& faces = rig.fine.faces();
  PosedRig out;
  out.surface.vertices = fine_vertices;
  out.surface.faces = faces;
  out.surface.vertex_normals = geometry::vertex_normals(fine_vertices, faces);
  const auto frames = geometry::face_frames(fine_vertices, faces);
  out.surface.face_quats = frames.quats;
  out.surface.face_centres = frames.centres;
  out.face_half_extents = frames.scales;
  out.coarse_vertices = coarse_vertices;
  out.coarse_faces = rig.coarse.faces();
  out.surface.delta_min =
      min_offsets(rig.offset_topology, fine_vertices.detach(), out.surface.vertex_normals.detach(),
                  coarse_vertices.detach());
  return out;
}

PosedRig pose_rig(const BodyRig& rig, const body::BodyParams& params) {
  at::NoGradGuard no_grad;
  const body::PosedBody posed = rig.fine.pose(params);
  const auto coarse = posed.vertices.slice(0, 0, rig.coarse.num_vertices());
  PosedRig out = surface_from_vertices(rig, posed.vertices, coarse);
  out.joint_transforms = posed.joint_transforms;
  return out;
}

}  // namespace dama::model

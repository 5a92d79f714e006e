#include "dama/body/body_checks.h"

#include <ATen/ATen.h>

#include <cmath>

#include "dama/core/error.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/trimesh.h"

namespace dama::body {
namespace {

// Σ over faces of the signed volume of the tetrahedron (o, a, b, c).
double cone_volume(const at::Tensor& v, const at::Tensor& faces, const at::Tensor& o) {
  const at::Tensor a = v.index_select(0, faces.select(1, 0)) - o;
  const at::Tensor b = v.index_select(0, faces.select(1, 1)) - o;
  const at::Tensor c = v.index_select(0, faces.select(1, 2)) - o;
  return (a * at::cross(b, c, -1)).sum().item<double>() / 6.0;
}

}  // namespace

BendCheck check_bend(const BodyModel& model, int64_t joint, const at::Tensor& axis_angle,
                     double radius) {
  require(joint >= 0 && joint < model.num_joints(), "joint", "joint index out of range");
  BendCheck out;
  out.joint = model.joint_names()[joint];
  out.angle_deg = axis_angle.norm().item<double>() * 180.0 / M_PI;
  const at::Tensor full = at::zeros({1, model.num_joints(), 3}, at::kDouble);
  full[0][joint] = axis_angle.to(at::kDouble);
  const at::Tensor shape = at::zeros({1, model.num_betas() + model.num_expression()}, at::kDouble);
  const PosedBody posed = model.forward(full, shape, at::zeros({1, 3}, at::kDouble));
  const at::Tensor rest = model.template_vertices().to(at::kDouble);
  const at::Tensor moved = posed.vertices[0];
  const at::Tensor faces = model.faces();

  const at::Tensor rest_joint = model.data().joint_template[joint].to(at::kDouble);
  const at::Tensor centres = geometry::face_centres(rest, faces);
  const at::Tensor region = at::nonzero((centres - rest_joint).norm(2, -1) < radius).view({-1});
  const at::Tensor local_faces = faces.index_select(0, region);
  out.faces_in_region = region.numel();
  const double v_rest = cone_volume(rest, local_faces, rest_joint);
  const double v_posed = cone_volume(moved, local_faces, posed.joints[0][joint]);
  out.local_volume_ratio = v_posed / v_rest;

  // Expected normals: rest normals carried by the face's mean blended rotation.
  const at::Tensor W = model.skinning_weights().to(at::kDouble);
  const at::Tensor Wf =
      (W.index_select(0, faces.select(1, 0)) + W.index_select(0, faces.select(1, 1)) +
       W.index_select(0, faces.select(1, 2))) /
      3.0;                                                                            // (F,J)
  const at::Tensor R = posed.skinning_transforms[0].narrow(1, 0, 3).narrow(2, 0, 3);  // (J,3,3)
  const at::Tensor M = at::matmul(Wf, R.reshape({-1, 9})).view({-1, 3, 3});
  const at::Tensor expected =
      at::matmul(M, geometry::face_normals(rest, faces).unsqueeze(-1)).squeeze(-1);
  const at::Tensor actual = geometry::face_normals(moved, faces);
  out.flipped_faces = ((expected * actual).sum(-1) <= 0).sum().item<int64_t>();
  out.self_intersections = geometry::find_self_intersections(moved, faces, 0).count;
  return out;
}

}  // namespace dama::body

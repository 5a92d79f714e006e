#pragma once
// Body models posed by linear blend skinning on SMPL-X's 55-joint tree (REFERENCE.md §D).
// SMPL-X files and the built-in procedural body both become a BodyModel; posing is written in
// libtorch ops, so it is differentiable in the pose, shape and translation tensors.
#include <ATen/core/Tensor.h>

#include <memory>
#include <string>
#include <vector>

#include "dama/body/body_params.h"
#include "dama/body/sparse_product.h"
#include "dama/geometry/trimesh.h"

namespace dama::body {

// Everything LBS needs. S = num_betas + num_expression shape coefficients.
struct LbsData {
  std::string name;       // "smplx", "builtin", ... (+ "/subdivided")
  at::Tensor v_template;  // (V,3) float32 canonical vertices
  at::Tensor faces;       // (F,3) int64
  at::Tensor shapedirs;   // (V,3,S) float32: betas, then expression
  int64_t num_betas = 0;
  int64_t num_expression = 0;
  at::Tensor joint_template;   // (J,3) rest joints at zero shape
  at::Tensor joint_shapedirs;  // (J,3,S) joint offsets per shape coefficient
  at::Tensor posedirs;  // (9(J−1), 3V) pose correctives (dense, or sparse COO), or undefined
  at::Tensor weights;   // (V,J) skinning weights, rows sum to 1
  std::vector<int64_t> parents;  // (J), parents[i] < i, −1 for the root
  std::vector<std::string> joint_names;
  at::Tensor hand_components_left;   // (45,45) PCA basis rows, or undefined (no PCA)
  at::Tensor hand_components_right;  // (45,45)
  at::Tensor hand_mean_left;         // (45) added to the hand pose (zeros: flat_hand_mean)
  at::Tensor hand_mean_right;        // (45)
  at::Tensor face_parent;            // (F) int64 face of the original template, after subdivision
};

struct PosedBody {
  at::Tensor vertices;             // (V,3) or (B,V,3) world positions
  at::Tensor normals;              // same shape, area-weighted unit vertex normals
  at::Tensor joints;               // (J,3) or (B,J,3) posed joint positions
  at::Tensor joint_transforms;     // (J,4,4) or (B,J,4,4) world frame of each joint: [R | j]
  at::Tensor skinning_transforms;  // (J,4,4) or (B,J,4,4) A_j: rest position → posed position
};

class BodyModel {
 public:
  // Validates shapes (throws dama::Error(source, ...)) and keeps the data.
  explicit BodyModel(LbsData data, const std::string& source = "body model");

  const std::string& name() const { return data_.name; }
  const LbsData& data() const { return data_; }
  int64_t num_vertices() const { return data_.v_template.size(0); }
  int64_t num_faces() const { return data_.faces.size(0); }
  int64_t num_joints() const { return static_cast<int64_t>(data_.parents.size()); }
  int64_t num_betas() const { return data_.num_betas; }
  int64_t num_expression() const { return data_.num_expression; }
  const at::Tensor& template_vertices() const { return data_.v_template; }  // (V,3)
  const at::Tensor& faces() const { return data_.faces; }                   // (F,3)
  const at::Tensor& skinning_weights() const { return data_.weights; }      // (V,J)
  const std::vector<std::string>& joint_names() const { return data_.joint_names; }
  const std::vector<int64_t>& parents() const { return data_.parents; }
  geometry::TriMesh canonical_mesh() const { return {data_.v_template, data_.faces}; }
  at::Device device() const { return data_.v_template.device(); }

  // The same model with its tensors on `device`: posing it takes parameters anywhere and poses
  // there (subdivided() and the constructor's checks are for CPU models).
  BodyModel to_device(at::Device device) const;

  // (S) shape vector from betas and expression (zero-padded; extra non-zero values are
  // dropped with a warning).
  at::Tensor shape_vector(const BodyParams& params) const;
  // (55,3) axis-angle of every joint: PCA hands decoded, hand mean added.
  at::Tensor full_pose(const BodyParams& params) const;
  // Shaped rest vertices (V,3) and joints (J,3) (no pose).
  at::Tensor shaped_vertices(const BodyParams& params) const;
  at::Tensor rest_joints(const BodyParams& params) const;
  // Shaped rest vertices plus the pose correctives of `params` (SMPL's v_posed), (V,3): the
  // positions that skinning then moves.
  at::Tensor corrected_rest_vertices(const BodyParams& params) const;

  PosedBody pose(const BodyParams& params) const;                     // unbatched outputs
  PosedBody pose_batch(const std::vector<BodyParams>& params) const;  // batched (B,...)

  // The differentiable core. full_pose: (B,J,3) axis-angle; shape: (B,S); transl: (B,3).
  PosedBody forward(const at::Tensor& full_pose, const at::Tensor& shape,
                    const at::Tensor& transl) const;

  // One level of midpoint subdivision per `levels`, carrying blend shapes, pose correctives
  // and skinning weights (midpoints average their edge's endpoints). Joints are unchanged.
  BodyModel subdivided(int levels = 1) const;

 private:
  struct Blended {
    at::Tensor v_posed;    // (B,V,3)
    at::Tensor joints;     // (B,J,3) rest joints
    at::Tensor rotations;  // (B,J,3,3)
  };
  Blended blend(const at::Tensor& full_pose, const at::Tensor& shape) const;

  LbsData data_;
  SparseMatrix posedirs_t_;      // (3V, 9(J−1)) the transpose, when posedirs is sparse
  SparseMatrix face_incidence_;  // (V,F) ones where a vertex is a corner of a face
  SparseMatrix sparse_weights_;  // (V,J) the skinning weights, when at most half are non-zero
  // The joint tree by depth, to pose the chain a level at a time (11 matrix products for
  // SMPL-X's 55 joints).
  struct JointLevels {
    std::vector<at::Tensor> joints;       // level k: (n_k) int64, the joints k links from the root
    std::vector<at::Tensor> parent_rows;  // level k ≥ 1: (n_k) int64, their parents' rows in k − 1
    at::Tensor rows;     // (J) int64: each joint's row in the levels laid end to end
    at::Tensor parents;  // (J − 1) int64: the parents of joints 1 … J − 1
  };
  static JointLevels joint_levels(const std::vector<int64_t>& parents);
  JointLevels levels_;
};

}  // namespace dama::body

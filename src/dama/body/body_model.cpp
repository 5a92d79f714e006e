#include "dama/body/body_model.h"

#include <ATen/ATen.h>

#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/small_vectors.h"
#include "dama/geometry/subdivision.h"

namespace dama::body {
namespace {

// Zero-pads or truncates a coefficient vector to n entries on `device`; warns when non-zero
// values drop.
at::Tensor fit_length(const at::Tensor& v, int64_t n, const char* what, at::Device device) {
  at::Tensor flat =
      v.defined() ? v.to(device, at::kFloat).reshape({-1}) : at::zeros({0}, at::device(device));
  if (flat.numel() == n) return flat;
  if (flat.numel() < n) return at::cat({flat, at::zeros({n - flat.numel()}, flat.options())});
  const at::Tensor extra = flat.narrow(0, n, flat.numel() - n);
  if (extra.abs().max().item<float>() > 0) {
    log_warn("the body model uses ", n, " ", what, "; ignoring ", flat.numel() - n,
             " further non-zero values");
  }
  return flat.narrow(0, 0, n);
}

// Area-weighted unit vertex normals for a batch: vertices (B,V,3), faces (F,3), incidence (V,F)
// ones where a vertex is a corner of a face.
at::Tensor batched_vertex_normals(const at::Tensor& v, const at::Tensor& faces,
                                  const SparseMatrix& incidence) {
  const int64_t B = v.size(0), V = v.size(1), F = faces.size(0);
  const at::Tensor f = faces.to(v.device());
  const at::Tensor v0 = v.index_select(1, f.select(1, 0));
  const at::Tensor v1 = v.index_select(1, f.select(1, 1));
  const at::Tensor v2 = v.index_select(1, f.select(1, 2));
  const at::Tensor n = at::cross(v1 - v0, v2 - v0, -1).permute({1, 0, 2}).reshape({F, B * 3});
  const at::Tensor sum = incidence.to(v.device(), v.scalar_type()).times(n);  // (V,3B)
  return geometry::unit_vectors(sum.view({V, B, 3}).permute({1, 0, 2}), 1e-20);
}

// (V,F) ones where vertex v is a corner of face f.
SparseMatrix face_incidence(const at::Tensor& faces, int64_t num_vertices) {
  const int64_t F = faces.size(0);
  const at::Tensor face_ids = at::arange(F, at::kLong).repeat({3});
  const at::Tensor corners = faces.t().reshape({-1});
  return SparseMatrix(at::sparse_coo_tensor(at::stack({corners, face_ids}),
                                            at::ones({3 * F}, at::kFloat), {num_vertices, F}));
}

void require_shape(const at::Tensor& t, const std::vector<int64_t>& shape, const std::string& what,
                   const std::string& source) {
  require(t.defined(), source, what + " is missing");
  require(t.sizes().vec() == shape, source,
          what + " has shape " + std::string(c10::str(t.sizes())) + ", expected " +
              std::string(c10::str(at::IntArrayRef(shape))));
}

// Sparse (P, 3V) correctives → (P, 3V'): old vertices keep their columns, a midpoint gets the
// mean of its two parents' columns.
at::Tensor subdivide_sparse_posedirs(const at::Tensor& posedirs, const geometry::Subdivision& sub,
                                     int64_t V) {
  const at::Tensor p = posedirs.coalesce();
  const at::Tensor idx = p.indices().contiguous();
  const at::Tensor val = p.values().to(at::kFloat).contiguous();
  const int64_t n = val.numel();
  const int64_t V2 = sub.vertex_parents.size(0);
  // For every old vertex: the new vertices that take a share of it.
  std::vector<std::vector<std::pair<int64_t, float>>> uses(V);
  const int64_t* parents = sub.vertex_parents.data_ptr<int64_t>();
  for (int64_t v = 0; v < V2; ++v) {
    if (v < V) {
      uses[v].push_back({v, 1.0f});
    } else {
      uses[parents[2 * v]].push_back({v, 0.5f});
      uses[parents[2 * v + 1]].push_back({v, 0.5f});
    }
  }
  std::vector<int64_t> rows, cols;
  std::vector<float> vals;
  const int64_t* r = idx.data_ptr<int64_t>();
  const int64_t* c = r + n;
  const float* x = val.data_ptr<float>();
  for (int64_t i = 0; i < n; ++i) {
    const int64_t v = c[i] / 3, k = c[i] % 3;
    for (const auto& [target, share] : uses[v]) {
      rows.push_back(r[i]);
      cols.push_back(3 * target + k);
      vals.push_back(share * x[i]);
    }
  }
  return at::sparse_coo_tensor(
             at::stack({at::tensor(rows, at::kLong), at::tensor(cols, at::kLong)}),
             at::tensor(vals, at::kFloat), {posedirs.size(0), 3 * V2})
      .coalesce();
}

}  // namespace

BodyModel::JointLevels BodyModel::joint_levels(const std::vector<int64_t>& parents) {
  const auto J = static_cast<int64_t>(parents.size());
  std::vector<int64_t> depth(J, 0), row_in_level(J, 0);
  std::vector<std::vector<int64_t>> joints, parent_rows;
  for (int64_t i = 0; i < J; ++i) {
    depth[i] = parents[i] < 0 ? 0 : depth[parents[i]] + 1;  // parents precede their children
    if (depth[i] == static_cast<int64_t>(joints.size())) {
      joints.emplace_back();
      parent_rows.emplace_back();
    }
    row_in_level[i] = static_cast<int64_t>(joints[depth[i]].size());
    joints[depth[i]].push_back(i);
    parent_rows[depth[i]].push_back(parents[i] < 0 ? 0 : row_in_level[parents[i]]);
  }
  JointLevels levels;
  std::vector<int64_t> rows(J);
  int64_t start = 0;
  for (std::size_t k = 0; k < joints.size(); ++k) {
    for (std::size_t r = 0; r < joints[k].size(); ++r) rows[joints[k][r]] = start + int64_t(r);
    start += static_cast<int64_t>(joints[k].size());
    levels.joints.push_back(at::tensor(joints[k], at::kLong));
    levels.parent_rows.push_back(at::tensor(parent_rows[k], at::kLong));
  }
  levels.rows = at::tensor(rows, at::kLong);
  levels.parents = at::tensor(std::vector<int64_t>(parents.begin() + 1, parents.end()), at::kLong);
  return levels;
}

BodyModel::BodyModel(LbsData data, const std::string& source) : data_(std::move(data)) {
  auto& d = data_;
  const int64_t V = d.v_template.defined() ? d.v_template.size(0) : 0;
  const int64_t J = static_cast<int64_t>(d.parents.size());
  const int64_t S = d.num_betas + d.num_expression;
  require(J == kNumJoints, source,
          "a body model needs SMPL-X's 55 joints, not " + std::to_string(J));
  require_shape(d.v_template, {V, 3}, "v_template", source);
  require(d.faces.defined() && d.faces.dim() == 2 && d.faces.size(1) == 3, source,
          "faces must be (F,3)");
  d.v_template = d.v_template.to(at::kFloat).contiguous();
  d.faces = d.faces.to(at::kLong).contiguous();
  require(d.faces.numel() == 0 ||
              (d.faces.min().item<int64_t>() >= 0 && d.faces.max().item<int64_t>() < V),
          source, "faces index vertices out of range");
  if (!d.shapedirs.defined()) d.shapedirs = at::zeros({V, 3, S});
  if (!d.joint_shapedirs.defined()) d.joint_shapedirs = at::zeros({J, 3, S});
  require_shape(d.shapedirs, {V, 3, S}, "shapedirs", source);
  require_shape(d.joint_template, {J, 3}, "joint template", source);
  require_shape(d.joint_shapedirs, {J, 3, S}, "joint shapedirs", source);
  require_shape(d.weights, {V, J}, "weights", source);
  if (d.posedirs.defined()) {
    require(d.posedirs.sizes().vec() == std::vector<int64_t>{9 * (J - 1), 3 * V}, source,
            "posedirs must be (" + std::to_string(9 * (J - 1)) + ", 3V)");
  }
  for (int64_t i = 0; i < J; ++i) {
    require(i == 0 ? d.parents[i] == -1 : (d.parents[i] >= 0 && d.parents[i] < i), source,
            "joint parents must precede their children (kintree_table)");
  }
  levels_ = joint_levels(d.parents);
  face_incidence_ = face_incidence(d.faces, V);
  if (d.joint_names.empty()) d.joint_names = joint_names();
  for (at::Tensor* t : {&d.shapedirs, &d.joint_template, &d.joint_shapedirs, &d.weights}) {
    *t = t->to(at::kFloat).contiguous();
  }
  if (V > 0 && d.weights.ne(0).sum().item<int64_t>() <= V * J / 2) {
    sparse_weights_ = SparseMatrix(d.weights.to_sparse());
  }
  if (d.posedirs.defined() && d.posedirs.is_sparse()) {
    d.posedirs = d.posedirs.to(at::kFloat).coalesce();
    posedirs_t_ = SparseMatrix(d.posedirs.t());
  } else if (d.posedirs.defined()) {
    d.posedirs = d.posedirs.to(at::kFloat).contiguous();
  }
  for (at::Tensor* t : {&d.hand_mean_left, &d.hand_mean_right}) {
    *t = t->defined() ? t->to(at::kFloat).reshape({45}).contiguous() : at::zeros({45});
  }
  for (at::Tensor* t : {&d.hand_components_left, &d.hand_components_right}) {
    if (t->defined()) *t = t->to(at::kFloat).reshape({-1, 45}).contiguous();
  }
}

at::Tensor BodyModel::shape_vector(const BodyParams& params) const {
  return at::cat(
      {fit_length(params.betas, data_.num_betas, "betas", device()),
       fit_length(params.expression, data_.num_expression, "expression coefficients", device())});
}

at::Tensor BodyModel::full_pose(const BodyParams& p) const {
  const auto on = [&](const at::Tensor& t) { return t.to(device(), at::kFloat); };
  auto hand = [&](const at::Tensor& pose, const at::Tensor& components, const at::Tensor& mean,
                  const char* field) {
    at::Tensor aa;
    if (pose.numel() == 45) {
      aa = on(pose).reshape({45});
    } else {
      require(components.defined(), field,
              name() + " has no hand PCA basis; give 45 axis-angle values");
      const int64_t K = pose.numel();
      require(K <= components.size(0), field,
              std::to_string(K) + " PCA coefficients but the model has " +
                  std::to_string(components.size(0)));
      aa = at::matmul(on(pose).reshape({1, K}), components.narrow(0, 0, K)).reshape({45});
    }
    return aa + mean;
  };
  const at::Tensor left =
      hand(p.left_hand_pose, data_.hand_components_left, data_.hand_mean_left, "left_hand_pose");
  const at::Tensor right = hand(p.right_hand_pose, data_.hand_components_right,
                                data_.hand_mean_right, "right_hand_pose");
  return at::cat({on(p.global_orient).reshape({3}), on(p.body_pose).reshape({63}),
                  on(p.jaw_pose).reshape({3}), on(p.leye_pose).reshape({3}),
                  on(p.reye_pose).reshape({3}), left, right})
      .view({kNumJoints, 3});
}

at::Tensor BodyModel::shaped_vertices(const BodyParams& params) const {
  const at::Tensor s = shape_vector(params);
  return data_.v_template + at::matmul(data_.shapedirs, s);
}

at::Tensor BodyModel::rest_joints(const BodyParams& params) const {
  const at::Tensor s = shape_vector(params);
  return data_.joint_template + at::matmul(data_.joint_shapedirs, s);
}

PosedBody BodyModel::pose(const BodyParams& params) const {
  params.validate("body parameters");
  PosedBody b = forward(full_pose(params).unsqueeze(0), shape_vector(params).unsqueeze(0),
                        params.transl.to(at::kFloat).reshape({1, 3}));
  return {b.vertices[0], b.normals[0], b.joints[0], b.joint_transforms[0],
          b.skinning_transforms[0]};
}

PosedBody BodyModel::pose_batch(const std::vector<BodyParams>& params) const {
  std::vector<at::Tensor> poses, shapes, transl;
  for (const auto& p : params) {
    p.validate("body parameters");
    poses.push_back(full_pose(p));
    shapes.push_back(shape_vector(p));
    transl.push_back(p.transl.to(at::kFloat).reshape({3}));
  }
  return forward(at::stack(poses), at::stack(shapes), at::stack(transl));
}

BodyModel::Blended BodyModel::blend(const at::Tensor& full_pose, const at::Tensor& shape) const {
  const auto& d = data_;
  const int64_t B = full_pose.size(0), V = num_vertices(), J = num_joints();
  const auto opts = full_pose.options();
  auto conv = [&](const at::Tensor& t) { return t.to(opts.device(), opts.dtype()); };
  const at::Tensor s = shape.to(opts.device(), opts.dtype()).reshape({B, -1});
  require(s.size(1) == d.num_betas + d.num_expression, "shape",
          "expected " + std::to_string(d.num_betas + d.num_expression) + " shape coefficients");

  // Blend shapes and joints: v_shaped = T + S·β, J = J_T + J_S·β.
  at::Tensor v_shaped = conv(d.v_template).unsqueeze(0).expand({B, V, 3});
  at::Tensor joints = conv(d.joint_template).unsqueeze(0).expand({B, J, 3});
  if (s.size(1) > 0) {
    v_shaped =
        v_shaped + at::matmul(conv(d.shapedirs).view({V * 3, -1}), s.t()).t().reshape({B, V, 3});
    joints = joints +
             at::matmul(conv(d.joint_shapedirs).view({J * 3, -1}), s.t()).t().reshape({B, J, 3});
  }
  const at::Tensor R = geometry::axis_angle_to_matrix(full_pose.reshape({B, J, 3}));  // (B,J,3,3)

  // Pose correctives from (R_j − I), j = 1..J−1, flattened row-major.
  at::Tensor v_posed = v_shaped;
  if (d.posedirs.defined()) {
    const at::Tensor eye = at::eye(3, opts);
    const at::Tensor feature = (R.narrow(1, 1, J - 1) - eye).reshape({B, 9 * (J - 1)});
    const at::Tensor offsets = d.posedirs.is_sparse()
                                   ? posedirs_t_.to(opts.device(), full_pose.scalar_type())
                                         .times(feature.t())
                                         .t()  // (B,3V)
                                   : at::matmul(feature, conv(d.posedirs));
    v_posed = v_shaped + offsets.reshape({B, V, 3});
  }
  return {v_posed, joints, R};
}

at::Tensor BodyModel::corrected_rest_vertices(const BodyParams& params) const {
  params.validate("body parameters");
  return blend(full_pose(params).unsqueeze(0), shape_vector(params).unsqueeze(0)).v_posed[0];
}

PosedBody BodyModel::forward(const at::Tensor& full_pose, const at::Tensor& shape,
                             const at::Tensor& transl) const {
  const auto& d = data_;
  const int64_t B = full_pose.size(0), V = num_vertices(), J = num_joints();
  const auto opts = full_pose.options();
  auto conv = [&](const at::Tensor& t) { return t.to(opts.device(), opts.dtype()); };
  const Blended blended = blend(full_pose, shape);
  const at::Tensor& v_posed = blended.v_posed;
  const at::Tensor& joints = blended.joints;
  const at::Tensor& R = blended.rotations;

  // Kinematic chain: G_i = G_parent · [R_i | J_i − J_parent], a level of the tree at a time.
  const auto on_device = [&](const at::Tensor& ids) { return ids.to(opts.device()); };
  const at::Tensor parent_ids = on_device(levels_.parents);
  const at::Tensor rel = at::cat(
      {joints.narrow(1, 0, 1), joints.narrow(1, 1, J - 1) - joints.index_select(1, parent_ids)}, 1);
  const at::Tensor local = geometry::make_rigid(R, rel);  // (B,J,4,4)
  std::vector<at::Tensor> level_G;
  for (std::size_t k = 0; k < levels_.joints.size(); ++k) {
    const at::Tensor here = local.index_select(1, on_device(levels_.joints[k]));
    level_G.push_back(
        k == 0
            ? here
            : at::matmul(level_G.back().index_select(1, on_device(levels_.parent_rows[k])), here));
  }
  const at::Tensor Gs = at::cat(level_G, 1).index_select(1, on_device(levels_.rows));  // (B,J,4,4)
  const at::Tensor Gr = Gs.narrow(2, 0, 3).narrow(3, 0, 3);
  const at::Tensor Gt = Gs.narrow(2, 0, 3).select(3, 3);
  // A_i = G_i · [I | −J_i].
  const at::Tensor At = Gt - at::matmul(Gr, joints.unsqueeze(-1)).squeeze(-1);

  // v = Σ_j W_vj A_j [v_posed; 1] + transl.
  const at::Tensor M = at::cat({Gr.reshape({B, J, 9}), At}, -1);  // (B,J,12)
  // One (V,J)·(J,12B) product, sparse where most weights are zero (a broadcast matmul would
  // copy the weights B times).
  const at::Tensor flat_M = M.permute({1, 0, 2}).reshape({J, B * 12});
  const at::Tensor T =
      (sparse_weights_.defined()
           ? sparse_weights_.to(opts.device(), full_pose.scalar_type()).times(flat_M)
           : at::mm(conv(d.weights), flat_M))
          .view({V, B, 12})
          .permute({1, 0, 2});  // (B,V,12)
  const at::Tensor Tr = T.narrow(2, 0, 9).view({B, V, 3, 3});
  const at::Tensor Tt = T.narrow(2, 9, 3);
  const at::Tensor t = transl.to(opts.device(), opts.dtype()).reshape({B, 1, 3});
  PosedBody out;
  out.vertices = at::matmul(Tr, v_posed.unsqueeze(-1)).squeeze(-1) + Tt + t;
  out.normals = batched_vertex_normals(out.vertices, d.faces, face_incidence_);
  out.joints = Gt + t;
  out.joint_transforms = geometry::make_rigid(Gr, Gt + t);
  out.skinning_transforms = geometry::make_rigid(Gr, At + t);
  return out;
}

BodyModel BodyModel::to_device(at::Device device) const {
  BodyModel m = *this;
  LbsData& d = m.data_;
  for (at::Tensor* t :
       {&d.v_template, &d.faces, &d.shapedirs, &d.joint_template, &d.joint_shapedirs, &d.posedirs,
        &d.weights, &d.hand_components_left, &d.hand_components_right, &d.hand_mean_left,
        &d.hand_mean_right, &d.face_parent, &m.levels_.rows, &m.levels_.parents}) {
    if (t->defined()) *t = t->to(device);
  }
  m.posedirs_t_ = posedirs_t_.to(device, at::kFloat);
  m.face_incidence_ = face_incidence_.to(device, at::kFloat);
  m.sparse_weights_ = sparse_weights_.to(device, at::kFloat);
  for (auto* level : {&m.levels_.joints, &m.levels_.parent_rows}) {
    for (at::Tensor& t : *level) t = t.to(device);
  }
  return m;
}

BodyModel BodyModel::subdivided(int levels) const {
  LbsData d = data_;
  for (int l = 0; l < levels; ++l) {
    const int64_t V = d.v_template.size(0);
    const geometry::Subdivision sub = geometry::subdivide_midpoint(d.v_template, d.faces);
    const int64_t V2 = sub.vertices.size(0);
    d.v_template = sub.vertices;
    d.faces = sub.faces;
    d.shapedirs = sub.interpolate(d.shapedirs);
    d.weights = sub.interpolate(d.weights);
    if (d.posedirs.defined() && d.posedirs.is_sparse()) {
      d.posedirs = subdivide_sparse_posedirs(d.posedirs, sub, V);
    } else if (d.posedirs.defined()) {
      const int64_t P = d.posedirs.size(0);
      const at::Tensor per_vertex = d.posedirs.view({P, V, 3}).permute({1, 0, 2});  // (V,P,3)
      d.posedirs = sub.interpolate(per_vertex).permute({1, 0, 2}).reshape({P, 3 * V2});
    }
    d.face_parent = d.face_parent.defined() ? sub.carry_faces(d.face_parent) : sub.face_parent;
  }
  if (levels > 0) d.name += "/subdivided" + (levels > 1 ? "x" + std::to_string(levels) : "");
  return BodyModel(std::move(d), name());
}

}  // namespace dama::body

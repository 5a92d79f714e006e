#pragma once
// Body parameters with SMPL-X names (DESIGN.md §4, body.npz). All tensors are float32, CPU,
// one-dimensional; axis-angle vectors are concatenated per joint (x, y, z).
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>
#include <vector>

#include "dama/core/json.h"

namespace dama::body {

struct BodyParams {
  at::Tensor betas;            // (S) shape coefficients (any length; missing ones are zero)
  at::Tensor expression;       // (E) expression coefficients (SMPL-X only)
  at::Tensor global_orient;    // (3) pelvis rotation, about the pelvis joint
  at::Tensor body_pose;        // (63) joints 1..21
  at::Tensor jaw_pose;         // (3)
  at::Tensor leye_pose;        // (3)
  at::Tensor reye_pose;        // (3)
  at::Tensor left_hand_pose;   // (45) axis-angle of joints 25..39, or (K < 45) PCA coefficients
  at::Tensor right_hand_pose;  // (45) or (K < 45)
  at::Tensor transl;           // (3) added last
  std::string gender = "neutral";

  // Zero pose and shape: 10 betas, 10 expression coefficients, 45-vector hands.
  BodyParams();

  bool left_hand_is_pca() const { return left_hand_pose.numel() != 45; }
  bool right_hand_is_pca() const { return right_hand_pose.numel() != 45; }

  // Throws dama::Error(source, ...) naming the field when a size is wrong or a value not finite.
  void validate(const std::string& source) const;
};

// The SMPL-X names of the parameter tensors, in body.npz order, and the tensor of a name
// (nullptr for another name); param_list() is "betas, expression, ..., transl" for messages.
const std::vector<std::string>& param_names();
at::Tensor* param_tensor(BodyParams& params, const std::string& name);
std::string param_list();

// The same body (betas, expression, gender) in the zero pose at the origin: canonical space.
BodyParams canonical_params(const BodyParams& params);

// AMASS SMPL-X order: global 3, body 63, jaw 3, leye 3, reye 3, left hand 45, right hand 45.
// The hands must be axis-angle (decode PCA coefficients with BodyModel::full_pose first).
at::Tensor to_pose165(const BodyParams& params);  // (165) float32
// pose: (165); transl (3) and betas (S) optional (undefined → zeros / ten zeros).
BodyParams from_pose165(const at::Tensor& pose, const at::Tensor& transl = {},
                        const at::Tensor& betas = {});

// body.npz: keys with SMPL-X names; any shape with the right element count is accepted
// ((1,63), (21,3), (63)); float32/float64; missing keys mean zeros; a 'gender' string is kept.
BodyParams read_body_params_npz(const std::filesystem::path& path);
void write_body_params_npz(const std::filesystem::path& path, const BodyParams& params);
// JSON: an object with the same keys holding (possibly nested) number arrays.
BodyParams body_params_from_json(const Json& json, const std::string& source);
Json body_params_to_json(const BodyParams& params);
// By extension: .npz or .json.
BodyParams read_body_params(const std::filesystem::path& path);
void write_body_params(const std::filesystem::path& path, const BodyParams& params);

}  // namespace dama::body

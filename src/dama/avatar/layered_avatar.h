#pragma once
// A layered avatar: garment and body layers of anchored Gaussians on one body, in stacking
// order from the body outwards, and its avatar directory (DESIGN.md §4):
//   avatar.json   version, layers (name, label, order, file, mean_param), body reference, config
//   layers/<name>.npz   face_id, bary_logits, offset_raw, offset_base, rot_rel, log_scale,
//                       opacity (activated, (0,1)), color (RGB), [local_xyz for `free`]
//   body.npz      the body parameters the avatar was reconstructed in
//   face_labels.npz  stage1, stage2: (F) int64 anchor-face labels of the reconstruction
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "dama/body/body_params.h"
#include "dama/core/json.h"
#include "dama/model/anchored.h"
#include "dama/model/body_rig.h"

namespace dama::avatar {

struct Layer {
  std::string name;                    // unique within the avatar: "upper", "upper_2", ...
  int label = 0;                       // core/labels.h id
  model::AnchoredGaussians gaussians;  // features: (N,3) RGB
};

struct BodyReference {
  std::string model = "builtin";  // "builtin" | "smplx"
  std::string model_path;         // SMPL-X file or folder
  std::string gender = "neutral";
  std::int64_t builtin_faces = 30000;
  int subdivide = 0;
  body::BodyParams params;  // the body the Gaussians are anchored to (refined when refined)
  std::optional<body::BodyParams> given_params;  // the fit given to reconstruct, when refined
};

// The label of every anchor face after label lifting and after its refinement (stages 1, 2).
struct FaceLabels {
  at::Tensor stage1;  // (F) int64, undefined when unknown
  at::Tensor stage2;  // (F) int64
};

struct LayeredAvatar {
  std::vector<Layer> layers;  // stacking order, body outwards
  BodyReference body;
  FaceLabels face_labels;
  Json config = Json::object();

  int find(const std::string& name) const;  // −1 when absent
  std::int64_t num_gaussians() const;
};

constexpr int kAvatarVersion = 1;
constexpr int kMaxSubdivide = 3;  // midpoint levels of the anchor body (each ×4 its faces)

void save_avatar(const std::filesystem::path& dir, const LayeredAvatar& avatar);
LayeredAvatar load_avatar(const std::filesystem::path& dir);

// The body model named by the reference (built-in body, or SMPL-X from model_path).
body::BodyModel load_body_model(const BodyReference& body, const std::string& source);
model::BodyRig make_rig(const BodyReference& body, const std::string& source);
// Throws dama::Error(source, ...) unless every layer's face ids and the stored face labels fit
// the rig's anchor mesh (an avatar edited by hand, or anchored to another body).
void check_anchors(const LayeredAvatar& avatar, const model::BodyRig& rig,
                   const std::string& source);

// Sets each layer's offset_base so that, on every face, it starts on top of the largest total
// offset of the layers below it (REFERENCE.md §C "Stacking"), in the avatar's current order,
// plus `gap` metres on faces that a lower layer covers (a cloth thickness: splats are composited
// in the order of their centres' depths, which cannot separate layers a fraction of a surfel
// apart). relief (F) float32, optional: metres taken off the base on those covered faces (never
// below 0); keep_clear_of_the_body drops the upper layers' own δ_min this way where a stack is
// pressed into the body (each layer still ends above the layers below it).
void restack(LayeredAvatar& avatar, const model::AnchorSurface& surface, double gap = 0,
             const at::Tensor& relief = {});

// Lowers the Gaussians that their offsets carry into another body part of the posed body (one
// inner thigh's garment into the other thigh, a sleeve pressed into the torso) along their own
// rays until they are outside under both penetration readings (model::lower_into_clearance),
// restacking after each round so that the layers above follow, up to `rounds` rounds; then
// compresses the stacks still pressed in: their free offsets halved, and the layers above the
// lowest sitting directly on the layer below (without their own δ_min). An avatar
// with nothing inside is left untouched. Returns how many Gaussians were lowered. In place.
std::int64_t keep_clear_of_the_body(LayeredAvatar& avatar, const model::PosedRig& posed,
                                    int rounds = 4);

// Removes, from every layer, the Gaussians still inside the posed body after
// keep_clear_of_the_body: those anchored where the body folds into itself (model::
// drop_inside_the_body). No other Gaussian moves. Returns how many. In place.
std::int64_t drop_gaussians_inside_the_body(LayeredAvatar& avatar, const model::PosedRig& posed);

// Every layer's world splats concatenated in stacking order; layer_of: (N) int64 layer index.
struct AvatarSplats {
  model::GaussianGeometry geometry;
  at::Tensor colors;    // (N,3)
  at::Tensor layer_of;  // (N) int64
};
AvatarSplats avatar_splats(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                           const std::vector<int>& layers = {});  // empty: all layers

}  // namespace dama::avatar

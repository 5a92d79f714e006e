#pragma once
// Binary glTF 2.0 (.glb) output of one skinned triangle mesh, loadable by Blender, game engines
// and assimp, and clean under the Khronos glTF validator.
//
// The file holds one scene: the joint hierarchy as nodes (local translation and rotation from the
// bind pose), a mesh node with one triangle primitive (POSITION with bounds, NORMAL, COLOR_0,
// JOINTS_0 as unsigned short, WEIGHTS_0, uint32 indices, one double-sided material) and one skin
// whose inverse bind matrices undo the bind pose, so the mesh appears as given until the joints
// move. Little-endian GLB layout: 12-byte header, JSON chunk padded with spaces, BIN chunk
// padded with zeros, every buffer view 4-byte aligned.
//
// write_parts_glb writes a static scene of several named meshes instead (no skin): one node,
// mesh, triangle primitive and material per part, textures embedded as PNG in the BIN chunk.
#include <ATen/core/Tensor.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dama::io {

struct SkinnedMesh {
  std::string name = "mesh";
  at::Tensor vertices;  // (V,3) float32 bind-pose positions
  at::Tensor faces;     // (F,3) int64
  at::Tensor normals;   // (V,3) float32, or undefined (computed from the faces)
  at::Tensor colors;    // (V,3) float32 in [0,1], or undefined (no COLOR_0)
  at::Tensor joints;    // (V,4) int64 joint indices (unused slots: weight 0)
  at::Tensor weights;   // (V,4) float32 ≥ 0, rows summing to 1

  std::vector<std::string> joint_names;  // (J)
  std::vector<int64_t> parents;          // (J) parents[j] < j, −1 for a root
  at::Tensor bind_transforms;            // (J,4,4) world transform of each joint at the bind pose
};

// The k largest of each row of dense skinning weights, renormalised to sum 1.
struct SkinWeights {
  at::Tensor joints;   // (V,k) int64; slots beyond a row's non-zero weights hold joint 0
  at::Tensor weights;  // (V,k) float32
};
// weights: (V,J) ≥ 0 with a positive sum per row.
SkinWeights limit_skin_weights(const at::Tensor& weights, int k = 4);

// Validates the mesh (throws dama::Error(path, ...) naming the field) and writes it atomically.
void write_glb(const std::filesystem::path& path, const SkinnedMesh& mesh);

// One static mesh of a multi-part scene.
struct GlbPart {
  std::string name;      // node and mesh name
  std::string material;  // material name
  at::Tensor vertices;   // (V,3) float32
  at::Tensor faces;      // (F,3) int64
  at::Tensor colors;     // (V,3) float32 in [0,1] (clamped), or undefined (no COLOR_0)
  at::Tensor uvs;        // (V,2) float32, or undefined (no TEXCOORD_0); (0,0): image top-left
  at::Tensor texture;    // (H,W,3) float32 in [0,1], or undefined: baseColorTexture (needs uvs)
  std::array<float, 4> base_color{1, 1, 1, 1};  // baseColorFactor, RGBA in [0,1]
};

// One scene with one root node per part, in order; normals are the area-weighted vertex
// normals of the faces; materials are double-sided, metallic 0, roughness 1. Validates every
// part (throws dama::Error(path, "part K (name): <field> ...")) and writes atomically.
void write_parts_glb(const std::filesystem::path& path, const std::vector<GlbPart>& parts);

}  // namespace dama::io

#pragma once
// Rendering a dressed avatar and writing its ground truth: one mesh for the renderer (body +
// garments, per-face labels, per-vertex colours, Lambertian light fixed in world space), views
// (RGB anti-aliased by supersampling, labels at pixel centres), per-layer meshes and dense
// area-uniform surface samples.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <vector>

#include "dama/geometry/camera.h"
#include "dama/geometry/trimesh.h"
#include "dama/render/mesh_renderer.h"
#include "dama/synth/garments.h"

namespace dama::synth {

// The whole avatar as one renderable mesh: the refined body (label skin) then each garment.
struct AvatarMesh {
  render::MeshRenderInput input;    // vertices, faces, vertex_colors, face_labels
  std::vector<int64_t> face_start;  // first face of the body (0) and of each garment; last = F
};
AvatarMesh avatar_mesh(const DressedAvatar& avatar);

// The scene light: overhead-frontal white light, fixed in world space, so the appearance does
// not depend on the view (representable by view-independent colours).
render::MeshLighting scene_lighting();

struct ViewImages {
  at::Tensor rgba;     // (H,W,4) float32: straight RGB (white where uncovered), alpha = coverage
  at::Tensor labels;   // (H,W) uint8 label of the front-most surface at the pixel centre
  at::Tensor depth;    // (H,W,1) float32 camera z at the pixel centre (0 = none)
  at::Tensor face_id;  // (H,W) int64 face of the AvatarMesh (−1 = none)
};
ViewImages render_view(const AvatarMesh& mesh, const geometry::Camera& camera, int supersample);

struct ColoredMesh {
  geometry::TriMesh mesh;
  at::Tensor colors;  // (V,3) float32
};

// The visible body part: refined body faces no garment covers (compacted).
ColoredMesh skin_surface(const DressedAvatar& avatar);
// Skin surface + all garments; *render_face (optional) receives each face's AvatarMesh face.
ColoredMesh full_surface(const DressedAvatar& avatar, std::vector<int64_t>* render_face = nullptr);

struct SurfaceSamples {
  at::Tensor points;   // (N,3) float32
  at::Tensor normals;  // (N,3) float32 face normals
  at::Tensor colors;   // (N,3) float32 interpolated vertex colours
  at::Tensor faces;    // (N) int64 face each sample lies on
};
// `count` area-uniform samples, deterministic from `seed`.
SurfaceSamples sample_surface(const ColoredMesh& mesh, int64_t count, std::uint64_t seed);
// Samples seen in at least one view: the pixel they project to shows their face, or another face
// of the same surface within `tolerance` metres of their depth (never another layer's: an inner
// garment 1 mm under an outer one is not seen). render_face maps sample faces to AvatarMesh faces.
at::Tensor visible_samples(const SurfaceSamples& samples, const std::vector<int64_t>& render_face,
                           const std::vector<geometry::Camera>& cameras,
                           const std::vector<ViewImages>& views, double tolerance = 0.002);
SurfaceSamples select_samples(const SurfaceSamples& samples, const at::Tensor& keep);

// Writes a mesh (with vertex colours) or a point cloud (with normals and colours) as PLY.
void write_colored_mesh(const std::filesystem::path& path, const ColoredMesh& mesh);
void write_samples(const std::filesystem::path& path, const SurfaceSamples& samples);

}  // namespace dama::synth

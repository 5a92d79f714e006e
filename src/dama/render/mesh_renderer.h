#pragma once
// Non-differentiable z-buffer triangle renderer for datasets, scans and ground truth.
// Same camera and pixel conventions as render::rasterize: OpenCV camera, pixel (col j, row i)
// sampled at (j+0.5, i+0.5). Attributes are interpolated perspective-correctly.
#include <ATen/core/Tensor.h>

#include <array>

#include "dama/geometry/camera.h"

namespace dama::render {

struct MeshRenderInput {
  at::Tensor vertices;       // (V,3) float32 world
  at::Tensor faces;          // (F,3) int64
  at::Tensor vertex_colors;  // (V,3) float32 [0,1], optional (with a texture: multiplies it)
  at::Tensor face_colors;    // (F,3) float32 [0,1], optional (used when vertex_colors is absent)
  at::Tensor face_uvs;       // (F,3,2) float32 texture coordinates per corner, optional
  at::Tensor texture;  // (Ht,Wt,3) float32 [0,1], optional; (u,v) = (0,0) is the top-left texel
  at::Tensor vertex_normals;  // (V,3) float32, optional (computed, area-weighted, when absent)
  at::Tensor face_labels;     // (F) int64 label ids, optional (0 everywhere when absent)
};

struct MeshLighting {
  bool enabled = false;  // colour ← colour · (ambient + diffuse · max(0, n·l)), n facing the camera
  std::array<float, 3> direction{0.3f, 0.8f, 0.5f};  // towards the light, world frame
  float ambient = 0.55f;
  float diffuse = 0.45f;
};

struct MeshRenderSettings {
  int supersample = 1;       // RGB and alpha are averaged over supersample² samples per pixel
  float near_plane = 0.01f;  // triangles with a vertex nearer than this are dropped (no clipping)
  std::array<float, 3> background{0.f, 0.f, 0.f};
  MeshLighting lighting;
};

struct MeshRenderResult {
  at::Tensor rgb;    // (H,W,3) float32, anti-aliased when supersample > 1
  at::Tensor alpha;  // (H,W,1) float32 coverage (fractional with supersampling)
  at::Tensor
      labels;  // (H,W) uint8 label id of the front-most surface at the pixel centre (0 = none)
  at::Tensor depth;    // (H,W,1) float32 camera-space z at the pixel centre (0 = none)
  at::Tensor face_id;  // (H,W) int64 front-most face at the pixel centre (−1 = none)
  at::Tensor
      normals;  // (H,W,3) float32 world-frame interpolated normal facing the camera (0 = none)
};

MeshRenderResult render_mesh(const MeshRenderInput& mesh, const geometry::Camera& camera,
                             const MeshRenderSettings& settings = {});

}  // namespace dama::render

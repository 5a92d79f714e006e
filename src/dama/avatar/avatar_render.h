#pragma once
// Rendering and exporting a layered avatar: composites (all layers or a subset) through the
// splat rasterizer, per-layer label images, and standard 3DGS PLY files.
#include <array>
#include <filesystem>
#include <vector>

#include "dama/avatar/layered_avatar.h"
#include "dama/geometry/camera.h"
#include "dama/render/rasterize.h"

namespace dama::avatar {

struct AvatarRender {
  at::Tensor rgb;     // (H,W,3) float32 composited on the background
  at::Tensor alpha;   // (H,W,1)
  at::Tensor labels;  // (H,W) uint8: label of the dominant layer where alpha > 0.5, else 0
};

// layers: indices into avatar.layers (empty = all). background: (3) RGB. The splats are
// rasterized on `device`; the images come back on the CPU.
AvatarRender render_avatar(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                           const geometry::Camera& camera, const std::vector<int>& layers = {},
                           const std::array<float, 3>& background = {1.f, 1.f, 1.f},
                           at::Device device = at::kCPU);

// A camera looking at the centre of the bounding box of `points` (N,3) from an azimuth (0 on +z,
// the body's front, counter-clockwise seen from above) and an elevation, at the distance where
// the box's bounding sphere fills the narrower field of view up to `margin`.
struct ViewSpec {
  double azimuth_deg = 0;
  double elevation_deg = 10;
  double fov_x_deg = 40;
  int width = 512;
  int height = 512;
  double margin = 1.1;
};
geometry::Camera framing_camera(const at::Tensor& points, const ViewSpec& spec,
                                const std::string& name = "");

// One PLY per layer plus full.ply under `dir`, world-space splats on `surface`.
void export_splats(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                   const std::filesystem::path& dir);

}  // namespace dama::avatar

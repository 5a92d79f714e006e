#pragma once
// Depth maps → points → normals (REFERENCE.md §C) and the 2DGS depth–normal consistency loss.
// Pixel (col j, row i) is sampled at (j + 0.5, i + 0.5), as in render::rasterize. Depth is the
// camera-space z (what rasterize() returns). Plain differentiable libtorch ops; the dtype and
// device follow the depth tensor.
#include <ATen/core/Tensor.h>

#include "dama/geometry/camera.h"

namespace dama::losses {

// depth: (H,W,1) or (H,W), H and W the camera's → (H,W,3) points in the camera frame.
at::Tensor depth_to_camera_points(const at::Tensor& depth, const geometry::Camera& camera);

// depth: (H,W,1) or (H,W) → (H,W,3) points in the world frame.
at::Tensor depth_to_points(const at::Tensor& depth, const geometry::Camera& camera);

// points: (H,W,3), one frame → (H,W,3) unit normals
// normalize((P[y+1] − P[y−1]) × (P[x+1] − P[x−1])), which faces the camera for a visible surface;
// the one-pixel border is 0.
at::Tensor points_to_normals(const at::Tensor& points);

// depth: (H,W,1) or (H,W) → (H,W,3) world-frame normals (points_to_normals of depth_to_points).
at::Tensor depth_to_normals(const at::Tensor& depth, const geometry::Camera& camera);

// 2DGS normal consistency: mean over all pixels of weight · (1 − N_rendered · N_depth), with
// N_depth = depth_to_normals(depth) (0 on the border). rendered_normals: (H,W,3) world frame (as
// rasterize() returns them: Σ w n, camera-facing); depth: (H,W,1); weight: (H,W,1) or undefined
// (= 1). Returns a scalar.
at::Tensor depth_normal_loss(const at::Tensor& rendered_normals, const at::Tensor& depth,
                             const geometry::Camera& camera, const at::Tensor& weight = {});

}  // namespace dama::losses

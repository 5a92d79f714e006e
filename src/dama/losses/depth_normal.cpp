#include "dama/losses/depth_normal.h"

#include <ATen/ATen.h>

#include <string>
#include <vector>

#include "dama/core/error.h"

namespace dama::losses {
namespace {

at::Tensor depth_plane(const at::Tensor& depth, const geometry::Camera& camera) {
  require(depth.defined(), "depth", "is undefined");
  const bool ok = (depth.dim() == 2 || (depth.dim() == 3 && depth.size(2) == 1)) &&
                  depth.size(0) == camera.height && depth.size(1) == camera.width;
  require(ok, "depth",
          "has shape " + c10::str(depth.sizes()) + ", expected (" + std::to_string(camera.height) +
              "," + std::to_string(camera.width) + ",1)");
  require(depth.is_floating_point(), "depth", "must be a floating-point tensor");
  return depth.dim() == 3 ? depth.squeeze(2) : depth;
}

}  // namespace

at::Tensor depth_to_camera_points(const at::Tensor& depth, const geometry::Camera& camera) {
  const at::Tensor z = depth_plane(depth, camera);
  const auto opts = z.options();
  const at::Tensor cols = at::arange(camera.width, opts) + 0.5;   // (W)
  const at::Tensor rows = at::arange(camera.height, opts) + 0.5;  // (H)
  // K⁻¹ (x, y, 1) for an upper-triangular K with optional skew.
  const at::Tensor yn = ((rows - camera.K[5]) / camera.K[4]).unsqueeze(1).expand_as(z);
  const at::Tensor xn = (cols.unsqueeze(0) - camera.K[2] - camera.K[1] * yn) / camera.K[0];
  return at::stack({xn * z, yn * z, z}, 2);
}

at::Tensor depth_to_points(const at::Tensor& depth, const geometry::Camera& camera) {
  const at::Tensor pc = depth_to_camera_points(depth, camera);
  // Rᵀ (p − t) with R and t as scalars: a tensor made of them on the host would be a copy to
  // the device, which waits for the device's queue, at every step.
  const auto& m = camera.world_to_camera;
  std::vector<at::Tensor> world;
  for (int k = 0; k < 3; ++k) {
    const double shift = m[k] * m[3] + m[4 + k] * m[7] + m[8 + k] * m[11];  // (Rᵀ t)_k
    world.push_back(pc.select(2, 0) * m[k] + pc.select(2, 1) * m[4 + k] +
                    pc.select(2, 2) * m[8 + k] - shift);
  }
  return at::stack(world, 2);
}

at::Tensor points_to_normals(const at::Tensor& points) {
  require(points.defined() && points.dim() == 3 && points.size(2) == 3, "points",
          "expected shape (H,W,3), got " +
              (points.defined() ? c10::str(points.sizes()) : std::string("undefined")));
  const int64_t H = points.size(0), W = points.size(1);
  at::Tensor normals = at::zeros_like(points);
  if (H < 3 || W < 3) return normals;
  const at::Tensor dy =
      points.slice(0, 2, H).slice(1, 1, W - 1) - points.slice(0, 0, H - 2).slice(1, 1, W - 1);
  const at::Tensor dx =
      points.slice(0, 1, H - 1).slice(1, 2, W) - points.slice(0, 1, H - 1).slice(1, 0, W - 2);
  const at::Tensor n = at::cross(dy, dx, 2);
  // sqrt(|n|² + tiny) keeps the gradient finite where the neighbourhood collapses to a point.
  const at::Tensor unit = n / at::sqrt((n * n).sum(2, true) + 1e-30);
  return at::constant_pad_nd(unit, {0, 0, 1, 1, 1, 1});
}

at::Tensor depth_to_normals(const at::Tensor& depth, const geometry::Camera& camera) {
  return points_to_normals(depth_to_points(depth, camera));
}

at::Tensor depth_normal_loss(const at::Tensor& rendered_normals, const at::Tensor& depth,
                             const geometry::Camera& camera, const at::Tensor& weight) {
  require(rendered_normals.defined() && rendered_normals.dim() == 3 &&
              rendered_normals.size(0) == camera.height &&
              rendered_normals.size(1) == camera.width && rendered_normals.size(2) == 3,
          "rendered_normals",
          "expected shape (" + std::to_string(camera.height) + "," + std::to_string(camera.width) +
              ",3)");
  const at::Tensor nd = depth_to_normals(depth, camera);
  at::Tensor per_pixel = 1 - (rendered_normals * nd).sum(2, true);  // (H,W,1)
  if (weight.defined()) {
    require(weight.dim() == 3 && weight.size(0) == camera.height &&
                weight.size(1) == camera.width && weight.size(2) == 1,
            "weight",
            "expected shape (" + std::to_string(camera.height) + "," +
                std::to_string(camera.width) + ",1)");
    per_pixel = per_pixel * weight;
  }
  return per_pixel.mean();
}

}  // namespace dama::losses

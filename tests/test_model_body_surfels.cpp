// The body's own surfels (one per face, in its plane, covering it) draw the body's silhouette.
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <cstdio>

#include "dama/body/builtin.h"
#include "dama/geometry/camera.h"
#include "dama/model/anchored.h"
#include "dama/model/body_rig.h"
#include "dama/render/mesh_renderer.h"
#include "dama/render/rasterize.h"

using namespace dama;

TEST(BodySurfels, RenderedSilhouetteMatchesTheMesh) {
  for (int subdivide : {0, 1}) {
    const model::BodyRig rig = model::make_body_rig(body::make_builtin_body(), subdivide);
    const model::PosedRig posed = model::pose_rig(rig, body::BodyParams{});
    const model::GaussianGeometry g = model::face_surfels(posed.surface, posed.face_half_extents);
    ASSERT_EQ(g.means.size(0), rig.fine.num_faces());
    EXPECT_TRUE((g.opacities > 0.99).all().item<bool>());
    for (const double azimuth : {0.0, 1.2, 2.6}) {
      const geometry::Vec3 eye{2.4 * std::sin(azimuth), -0.1, 2.4 * std::cos(azimuth)};
      // A close-up (≈ 1 mm pixels): surfels are many pixels wide, so what is compared is their
      // coverage, not the rasterizer's one-pixel screen-space low-pass filter, which widens any
      // silhouette by about a pixel (a 20 % excess for a whole body at 256²).
      const geometry::Camera cam = geometry::look_at(eye, {0, -0.35, 0}, {0, 1, 0}, 12.0, 512, 512);
      const auto splats = render::rasterize(
          {g.means, g.quats, g.scales, g.opacities, torch::ones({g.means.size(0), 1})}, cam);
      render::MeshRenderInput mesh;
      mesh.vertices = posed.surface.vertices;
      mesh.faces = posed.surface.faces;
      const auto reference = render::render_mesh(mesh, cam);
      const auto a = splats.alpha.squeeze(2) > 0.5, b = reference.face_id >= 0;
      const double iou = (a & b).sum().item<double>() / (a | b).sum().item<double>();
      EXPECT_GE(iou, 0.98) << "subdivide " << subdivide << ", azimuth " << azimuth << ": splats "
                           << a.sum().item<int64_t>() << " px, mesh " << b.sum().item<int64_t>()
                           << " px, both " << (a & b).sum().item<int64_t>();
      EXPECT_GT(b.sum().item<int64_t>(), 50000);
      std::printf("subdivide %d azimuth %.1f IoU %.4f\n", subdivide, azimuth, iou);
    }
  }
}

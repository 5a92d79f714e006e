// Gaussians that a large offset carries into another body part are lowered until they are out,
// and no other Gaussian moves.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/geometry/primitives.h"
#include "dama/model/clearance.h"

using namespace dama;

TEST(Clearance, LowersOnlyTheGaussiansInsideAnotherPartUntilTheyAreOut) {
  // Two balls 10 cm apart (gap 2 cm); Gaussians on ball A at 4 cm offsets: those facing ball B
  // end inside it.
  const auto a = geometry::make_icosphere(3, 0.04, 0, 0, 0),
             b = geometry::make_icosphere(3, 0.04, 0.1, 0, 0);
  const auto vertices = torch::cat({a.vertices, b.vertices});
  const auto faces = torch::cat({a.faces, b.faces + a.num_vertices()});
  model::AnchorSurface s;
  s.vertices = vertices;
  s.faces = faces;
  s.vertex_normals = torch::cat({a.vertex_normals(), b.vertex_normals()});
  const auto frames = geometry::face_frames(vertices, faces);
  s.face_quats = frames.quats;
  s.face_centres = frames.centres;
  s.delta_min = torch::full({faces.size(0)}, 2e-3f);
  auto g = model::init_on_faces(torch::arange(a.num_faces(), torch::kLong), s, frames.scales, {});
  model::set_offsets(g, s, torch::full({g.size()}, 0.04f));
  const auto before = model::means(g, s);
  const auto inside_before = model::body_clearance(before, vertices, faces) < 2e-5;
  ASSERT_GT(inside_before.sum().item<int64_t>(), 5);
  const auto lowered = model::lower_into_clearance(g, s, vertices, faces);
  EXPECT_EQ(lowered, inside_before.sum().item<int64_t>());
  const auto after = model::means(g, s);
  EXPECT_GE(model::body_clearance(after, vertices, faces).min().item<double>(), 2e-5);
  const auto moved = (after - before).norm(2, 1) > 1e-7;
  EXPECT_TRUE(moved.eq(inside_before).all().item<bool>()) << "only the inside ones move";
  // They were lowered along their rays, not dropped to the body: some clearance is kept.
  EXPECT_GT(model::offsets(g, s).masked_select(inside_before).max().item<double>(), 0.01);
}

// Gaussians that a large offset carries into another body part are lowered until they are out,
// and no other Gaussian moves.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/geometry/primitives.h"
#include "dama/model/clearance.h"

using namespace dama;

namespace {

// Two balls of radius 4 cm, their centres `distance` apart along x, as one body; Gaussians on
// every face of ball A.
struct TwoBalls {
  at::Tensor vertices, faces;
  model::AnchorSurface s;
  model::AnchoredGaussians g;
};

TwoBalls two_balls(double distance) {
  const auto a = geometry::make_icosphere(3, 0.04, 0, 0, 0),
             b = geometry::make_icosphere(3, 0.04, distance, 0, 0);
  TwoBalls t;
  t.vertices = torch::cat({a.vertices, b.vertices});
  t.faces = torch::cat({a.faces, b.faces + a.num_vertices()});
  t.s.vertices = t.vertices;
  t.s.faces = t.faces;
  t.s.vertex_normals = torch::cat({a.vertex_normals(), b.vertex_normals()});
  const auto frames = geometry::face_frames(t.vertices, t.faces);
  t.s.face_quats = frames.quats;
  t.s.face_centres = frames.centres;
  t.s.delta_min = torch::full({t.faces.size(0)}, 2e-3f);
  t.g = model::init_on_faces(torch::arange(a.num_faces(), torch::kLong), t.s, frames.scales, {});
  return t;
}

}  // namespace

TEST(Clearance, LowersOnlyTheGaussiansInsideAnotherPartUntilTheyAreOut) {
  // Two balls 10 cm apart (gap 2 cm); Gaussians on ball A at 4 cm offsets: those facing ball B
  // end inside it.
  auto [vertices, faces, s, g] = two_balls(0.1);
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

TEST(Clearance, GaussiansAnchoredInsideAnotherPartAreRemovedAndNoOtherMoves) {
  // Ball B overlaps ball A (centres 6 cm apart): the faces of A inside B cannot be lifted out by
  // any positive offset, so lowering leaves them inside and dropping removes exactly them.
  auto [vertices, faces, s, g] = two_balls(0.06);
  model::set_offsets(g, s, torch::full({g.size()}, 0.004f));
  model::lower_into_clearance(g, s, vertices, faces);
  const auto means = model::means(g, s);
  const auto inside = model::body_clearance(means, vertices, faces) < model::kClearanceMargin;
  const int64_t n_inside = inside.sum().item<int64_t>();
  ASSERT_GT(n_inside, 10) << "lowering cannot lift an anchor point out of another part";
  const int64_t before = g.size();
  EXPECT_EQ(model::drop_inside_the_body(g, s, vertices, faces), n_inside);
  EXPECT_EQ(g.size(), before - n_inside);
  EXPECT_TRUE(torch::allclose(model::means(g, s), means.index({at::logical_not(inside)})));
  EXPECT_GE(model::body_clearance(model::means(g, s), vertices, faces).min().item<double>(),
            model::kClearanceMargin);
  EXPECT_EQ(model::drop_inside_the_body(g, s, vertices, faces), 0);
}

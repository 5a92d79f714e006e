// The offset-error metric on hand-made cases with known answers, the ray queries under it, and
// the skin the per-layer Chamfer distance counts.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/core/labels.h"
#include "dama/eval/evaluate.h"
#include "dama/eval/offset_error.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/primitives.h"
#include "dama/geometry/trimesh.h"
#include "support/test_support.h"

using namespace dama;

namespace {

// An n×n grid of squares over [−0.5, 0.5]² in the plane z = f(x, y), two triangles each.
geometry::TriMesh grid(int n, const std::function<double(double, double)>& f) {
  std::vector<float> v;
  std::vector<std::int64_t> t;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const double x = -0.5 + static_cast<double>(j) / n, y = -0.5 + static_cast<double>(i) / n;
      v.insert(v.end(),
               {static_cast<float>(x), static_cast<float>(y), static_cast<float>(f(x, y))});
    }
  }
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const std::int64_t a = i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
      t.insert(t.end(), {a, b, d, a, d, c});
    }
  }
  return {torch::tensor(v).view({-1, 3}), torch::tensor(t).view({-1, 3})};
}

// The flat body z = 0 with normals +z, as an anchor surface (δ_min = 0).
model::AnchorSurface flat_surface(int n) {
  const auto m = grid(n, [](double, double) { return 0.0; });
  model::AnchorSurface s;
  s.vertices = m.vertices;
  s.faces = m.faces;
  s.vertex_normals = torch::tensor({0.f, 0.f, 1.f}).repeat({m.vertices.size(0), 1});
  const auto frames = geometry::face_frames(m.vertices, m.faces);
  s.face_quats = frames.quats;
  s.face_centres = frames.centres;
  s.delta_min = torch::zeros({m.faces.size(0)});
  return s;
}

}  // namespace

TEST(RayHits, FirstCrossingFromEitherSideAndMisses) {
  const auto sphere = geometry::make_icosphere(4, 1.0);
  const geometry::MeshDistance d(sphere.vertices, sphere.faces);
  const auto o = torch::tensor({0.f, 0.f, 0.f, 0.f, 0.f, -3.f, 5.f, 5.f, 5.f}).view({3, 3});
  const auto dir = torch::tensor({1.f, 0.f, 0.f, 0.f, 0.f, 1.f, 1.f, 0.f, 0.f}).view({3, 3});
  const auto t = d.ray_hits(o, dir, 10.0);
  // From the centre the ray leaves the inscribed polyhedron a little before r = 1.
  EXPECT_NEAR(t[0].item<double>(), 1.0, 2e-3);
  EXPECT_NEAR(t[1].item<double>(), 2.0, 2e-3);  // enters from outside: the nearer crossing
  EXPECT_TRUE(std::isnan(t[2].item<double>()));
  EXPECT_TRUE(std::isnan(d.ray_hits(o.slice(0, 1, 2), dir.slice(0, 1, 2), 1.5)[0].item<double>()))
      << "a crossing beyond t_max is no hit";
}

TEST(OffsetError, TiltedTruthPlaneGivesTheKnownErrors) {
  const auto s = flat_surface(20);
  // Gaussians at the face centroids with known heights δ = 1 cm + 2 cm · x.
  model::InitOptions io;
  const auto faces = torch::arange(s.faces.size(0), torch::kLong);
  auto g = model::init_on_faces(faces, s, torch::full({s.faces.size(0), 2}, 0.01f), io);
  const auto x = s.face_centres.select(1, 0);
  model::set_offsets(g, s, 0.01 + 0.02 * x);
  EXPECT_LT((model::offsets(g, s) - (0.01 + 0.02 * x)).abs().max().item<double>(), 1e-6);
  // The truth: z = 0.04 + 0.03 x over x ∈ [−0.5, 0.5], so the error is δ − t = −0.03 − 0.01 x.
  const auto truth = grid(40, [](double xx, double) { return 0.04 + 0.03 * xx; });
  const geometry::MeshDistance td(truth.vertices, truth.faces);
  const eval::OffsetError e = eval::offset_error(g, s, td);
  EXPECT_EQ(e.gaussians, g.size());
  EXPECT_EQ(e.measured, g.size());
  const auto expected_mm = (-0.03 - 0.01 * x) * 1000;
  EXPECT_LT((e.errors_mm - expected_mm).abs().max().item<double>(), 1e-3);
  const auto abs_sorted = std::get<0>(expected_mm.abs().to(torch::kDouble).sort());
  const double n1 = static_cast<double>(abs_sorted.numel() - 1);
  const auto q = [&](double p) {
    const auto lo = static_cast<std::int64_t>(std::floor(p * n1));
    const double w = p * n1 - lo;
    return (1 - w) * abs_sorted[lo].item<double>() + w * abs_sorted[lo + 1].item<double>();
  };
  EXPECT_NEAR(e.median_abs_mm, q(0.5), 1e-3);
  EXPECT_NEAR(e.p90_abs_mm, q(0.9), 1e-3);
  EXPECT_NEAR(e.mean_signed_mm, expected_mm.mean().item<double>(), 1e-3);
  EXPECT_NEAR(e.median_truth_mm, 40.0, 1.0);
}

TEST(OffsetError, RaysThatMissTheTruthAreNotMeasured) {
  const auto s = flat_surface(10);
  const auto faces = torch::arange(s.faces.size(0), torch::kLong);
  auto g = model::init_on_faces(faces, s, torch::full({s.faces.size(0), 2}, 0.01f), {});
  model::set_offsets(g, s, torch::full({g.size()}, 0.03f));
  // The truth covers only x > 0 (a grid squeezed into [0, 0.5]) at 3 cm: errors 0 there.
  auto truth = grid(10, [](double, double) { return 0.03; });
  truth.vertices.select(1, 0).copy_(truth.vertices.select(1, 0) * 0.5 + 0.25);
  const geometry::MeshDistance td(truth.vertices, truth.faces);
  const eval::OffsetError e = eval::offset_error(g, s, td);
  const auto right = (s.face_centres.select(1, 0) > 0).sum().item<std::int64_t>();
  EXPECT_EQ(e.measured, right);
  EXPECT_LT(e.median_abs_mm, 1e-3);
  EXPECT_LT(e.p90_abs_mm, 1e-3);
}

TEST(OffsetError, HistogramBinsAndClampsAndThePngIsWritten) {
  const auto e = torch::tensor({-100.f, -29.5f, -0.5f, 0.f, 0.5f, 29.f, 100.f});
  const auto h = eval::histogram(e, 30, 60);
  ASSERT_EQ(h.size(), 60u);
  EXPECT_EQ(h[0], 2);   // −100 (clamped) and −29.5
  EXPECT_EQ(h[29], 1);  // −0.5
  EXPECT_EQ(h[30], 2);  // 0 and 0.5
  EXPECT_EQ(h[59], 2);  // 29 and 100 (clamped)
  test::TempDir dir;
  eval::write_histogram_png(dir / "h.png", {{"a", {255, 0, 0}, h}, {"b", {0, 255, 0}, h}}, 10);
  EXPECT_TRUE(std::filesystem::exists(dir / "h.png"));
}

TEST(ChamferMeans, SkinCountsWhereTheLayersOverItLetHalfTheLightThrough) {
  const model::AnchorSurface s = flat_surface(2);  // 8 faces
  const auto half_extents = torch::full({s.faces.size(0), 2}, 0.1f);
  model::InitOptions one;
  avatar::LayeredAvatar a;
  a.layers.push_back(
      {"skin", kSkin, model::init_on_faces(torch::arange(8, torch::kLong), s, half_extents, one)});
  // Faces 0-2: one opaque shirt Gaussian each; face 3: two at α 0.3 (½ < 0.7² = 0.49: covered);
  // face 4: one at α 0.3 (0.7 of the light through: the skin is shown); faces 5-7: none.
  auto shirt =
      model::init_on_faces(torch::tensor({0, 1, 2, 3, 3, 4}, torch::kLong), s, half_extents, one);
  const float logit_03 = std::log(0.3f / 0.7f);
  shirt.opacity_logit.slice(0, 3).fill_(logit_03);
  a.layers.push_back({"upper", kUpper, shirt});
  const auto means = eval::chamfer_means(a, s);
  ASSERT_EQ(means.size(), 2u);
  EXPECT_EQ(means[1].size(0), 6);  // a garment keeps all of its Gaussians
  const auto skin_all = model::means(a.layers[0].gaussians, s);
  ASSERT_EQ(means[0].size(0), 4);
  EXPECT_TRUE(torch::equal(means[0], skin_all.slice(0, 4)));  // faces 4-7
}

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/eval/metrics.h"
#include "dama/geometry/primitives.h"

using namespace dama;

namespace {

// (n², 3) points of a planar grid z = 0 with `spacing` metres between neighbours.
at::Tensor grid(int n, double spacing) {
  const at::Tensor t = torch::arange(n, at::kDouble) * spacing;
  const auto xy = torch::meshgrid({t, t}, "ij");
  return torch::stack({xy[0].reshape(-1), xy[1].reshape(-1), torch::zeros({n * n}, at::kDouble)}, 1)
      .to(at::kFloat);
}

}  // namespace

TEST(Metrics, PsnrOfAKnownError) {
  const at::Tensor a = torch::full({8, 8, 3}, 0.5f);
  EXPECT_NEAR(eval::psnr(a + 0.1f, a), 20.0, 1e-4);  // MSE 0.01
  EXPECT_TRUE(std::isinf(eval::psnr(a, a)));
}

TEST(Metrics, ChamferIsZeroForIdenticalSetsAndTheShiftForAShiftedGrid) {
  const at::Tensor p = grid(30, 0.01);
  EXPECT_NEAR(eval::chamfer(p, p).mean_mm, 0.0, 1e-9);
  const at::Tensor shifted = p + torch::tensor({0.f, 0.f, 0.004f});  // 4 mm off the plane
  const auto c = eval::chamfer(p, shifted);
  EXPECT_NEAR(c.mean_mm, 4.0, 1e-3);
  EXPECT_NEAR(c.a_to_b_mm, 4.0, 1e-3);
  EXPECT_NEAR(c.b_to_a_mm, 4.0, 1e-3);
  // One-sided: a subset of the grid is 0 away from the grid, the grid is not from the subset.
  const auto half = eval::chamfer(p.slice(0, 0, 450), p);
  EXPECT_NEAR(half.a_to_b_mm, 0.0, 1e-9);
  EXPECT_GT(half.b_to_a_mm, 10.0);
}

TEST(Metrics, PenetrationOfPointsAroundASphere) {
  const geometry::TriMesh sphere = geometry::make_icosphere(5, 0.3);
  // 300 directions; 90 points 10 mm inside, 210 points 5 mm outside.
  torch::manual_seed(0);
  const at::Tensor dirs = torch::nn::functional::normalize(
      torch::randn({300, 3}, at::kDouble), torch::nn::functional::NormalizeFuncOptions().dim(1));
  at::Tensor radius = torch::full({300, 1}, 0.305, at::kDouble);
  radius.slice(0, 0, 90).fill_(0.29);
  const at::Tensor points = (dirs * radius).to(at::kFloat);
  for (const auto& r : {eval::penetration_paper(points, sphere.vertices, sphere.faces),
                        eval::penetration_exact(points, sphere.vertices, sphere.faces)}) {
    EXPECT_EQ(r.points, 300);
    EXPECT_EQ(r.penetrating, 90);
    EXPECT_NEAR(r.rate_percent, 30.0, 1e-9);
    // The tessellated sphere lies within 0.1 mm inside the true one at level 5 (r = 0.3 m).
    EXPECT_NEAR(r.depth_mm, 10.0, 0.15);
  }
  const auto none = eval::penetration_exact(points.slice(0, 90), sphere.vertices, sphere.faces);
  EXPECT_EQ(none.penetrating, 0);
  EXPECT_EQ(none.depth_mm, 0.0);
}

TEST(Metrics, SegmentationScoresOfKnownOverlaps) {
  // Truth: left half label 1, right half label 2 (4×4). Prediction: label 1 spills one column
  // into label 2's half.
  at::Tensor truth = torch::zeros({4, 4}, at::kLong);
  truth.slice(1, 0, 2).fill_(1);
  truth.slice(1, 2, 4).fill_(2);
  at::Tensor pred = truth.clone();
  pred.select(1, 2).fill_(1);
  eval::Confusion c(3);
  c.add(pred, truth);
  // IoU(1) = 8/12, IoU(2) = 4/8; Acc(1) = 1, Acc(2) = 0.5; F1(1) = 2·8/(12+8), F1(2) = 2·4/(4+8).
  EXPECT_NEAR(c.miou(), (8.0 / 12 + 4.0 / 8) / 2, 1e-12);
  EXPECT_NEAR(c.macc(), (1.0 + 0.5) / 2, 1e-12);
  EXPECT_NEAR(c.mf1(), (16.0 / 20 + 8.0 / 12) / 2, 1e-12);
  const auto iou = c.iou_per_class();
  EXPECT_NEAR(iou[1], 8.0 / 12, 1e-12);
  EXPECT_NEAR(iou[2], 0.5, 1e-12);
  EXPECT_TRUE(std::isnan(iou[0]) || iou[0] >= 0);  // background is not part of the means
  EXPECT_THROW(c.add(pred, truth.slice(0, 0, 2)), std::exception);
}

TEST(Metrics, SilhouetteErrorSplitsTheErrorByDistanceToTheTrueOutline) {
  // 12×12 image, foreground rows/cols 3..8; band_px 1 → the band is rows/cols 2..9 minus 4..7.
  auto fg = torch::zeros({12, 12}, torch::kBool);
  fg.slice(0, 3, 9).slice(1, 3, 9).fill_(true);
  const auto truth = torch::full({12, 12, 3}, 0.5f);
  auto image = truth.clone();
  image[2][5].fill_(0.5f + 0.2f);  // true background, next to the outline: in the band
  image[5][5].fill_(0.5f + 0.1f);  // deep inside: outside the band
  eval::SilhouetteError s(1);
  s.add(image, truth, fg);
  const double band_se = 0.2 * 0.2, inside_se = 0.1 * 0.1;
  EXPECT_NEAR(s.band_share(), band_se / (band_se + inside_se), 1e-6);
  EXPECT_NEAR(s.background_share(), band_se / (band_se + inside_se), 1e-6);
  const int band_pixels = 8 * 8 - 4 * 4;
  EXPECT_NEAR(s.psnr_outside_band(), 10 * std::log10((144.0 - band_pixels) / inside_se), 1e-4);
  EXPECT_THROW(s.add(image, truth, fg.slice(0, 0, 6)), Error);
}

TEST(Metrics, SilhouetteCoverageCountsBothWaysAgainstTheTrueSilhouette) {
  auto truth = torch::zeros({12, 12}, torch::kUInt8);
  truth.slice(0, 3, 9).slice(1, 3, 9).fill_(kUpper);  // 36 pixels
  truth.slice(0, 3, 5).slice(1, 3, 9).fill_(kSkin);   // 12 of them skin
  auto rendered = truth.clone();
  rendered.slice(0, 3, 9).select(1, 9).fill_(kUpper);  // 6 pixels too wide on the right
  rendered[2][4] = kSkin;                              // 1 above
  rendered[5][5] = 0;                                  // a hole in the shirt
  rendered[6][4] = 0;                                  // and another
  rendered[3][3] = 0;                                  // and one in the skin
  eval::SilhouetteError s;
  EXPECT_EQ(s.covered_outside_percent(), 0.0);
  s.add_coverage(rendered > 0, truth, rendered);
  EXPECT_NEAR(s.covered_outside_percent(), 100.0 * 7 / 36, 1e-12);
  EXPECT_NEAR(s.uncovered_inside_percent(), 100.0 * 3 / 36, 1e-12);
  EXPECT_NEAR(s.covered_outside_percent(kUpper), 100.0 * 6 / 36, 1e-12);
  EXPECT_NEAR(s.covered_outside_percent(kSkin), 100.0 * 1 / 36, 1e-12);
  EXPECT_EQ(s.covered_outside_percent(kHair), 0.0);
  EXPECT_NEAR(s.uncovered_inside_percent(kUpper), 100.0 * 2 / 36, 1e-12);
  EXPECT_NEAR(s.uncovered_inside_percent(kSkin), 100.0 * 1 / 36, 1e-12);
  s.add_coverage(truth > 0, truth, truth);  // a perfect second view halves every share
  EXPECT_NEAR(s.covered_outside_percent(), 100.0 * 7 / 72, 1e-12);
  EXPECT_NEAR(s.uncovered_inside_percent(kSkin), 100.0 * 1 / 72, 1e-12);
  // Without rendered labels (plain 2DGS) the totals hold and the shares go to label 0.
  eval::SilhouetteError unlabelled;
  unlabelled.add_coverage(rendered > 0, truth);
  EXPECT_NEAR(unlabelled.covered_outside_percent(), 100.0 * 7 / 36, 1e-12);
  EXPECT_NEAR(unlabelled.covered_outside_percent(0), 100.0 * 7 / 36, 1e-12);
  EXPECT_EQ(unlabelled.covered_outside_percent(kUpper), 0.0);
  EXPECT_NEAR(unlabelled.uncovered_inside_percent(kUpper), 100.0 * 2 / 36, 1e-12);
  EXPECT_THROW(s.add_coverage(rendered.slice(0, 0, 6) > 0, truth, rendered), Error);
  EXPECT_THROW(s.add_coverage(rendered > 0, truth, rendered.clone().fill_(kNumLabels)), Error);
}

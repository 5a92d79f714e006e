// Training views: compositing through the alpha matte, labels of partly covered pixels, which
// alpha channels count as a matte, and resizing.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "dama/core/labels.h"
#include "dama/geometry/camera.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"
#include "dama/recon/training_data.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

geometry::Camera camera(int width, int height) {
  geometry::OrbitSpec orbit;
  orbit.count = 1;
  orbit.width = width;
  orbit.height = height;
  return geometry::orbit_cameras(orbit).front();
}

// A 1×3 view of colour c = (0.2, 0.4, 0.6) at coverages 1, 0.25 and 0, as a renderer composites
// it on white; the mask holds the label at pixel centres (coverage ≥ 0.5).
recon::View one_row(bool with_alpha) {
  recon::View v;
  v.camera = camera(3, 1);
  const auto c = at::tensor({0.2f, 0.4f, 0.6f}).view({1, 1, 3});
  const auto a = at::tensor({1.f, 0.25f, 0.f}).view({1, 3, 1});
  v.rgb = c * a + (1 - a);
  v.mask = at::tensor({kUpper, 0, 0}, at::kLong).view({1, 3});
  if (with_alpha) v.alpha = a;
  return v;
}

recon::View square(int size, int label_from, int label_to) {
  recon::View v;
  v.camera = camera(size, size);
  v.rgb = at::ones({size, size, 3});
  v.mask = at::zeros({size, size}, at::kLong);
  v.mask.slice(1, label_from, label_to).fill_(kLower);
  v.alpha = (v.mask > 0).unsqueeze(2).to(at::kFloat);
  return v;
}

}  // namespace

TEST(TrainingData, TheMatteCompositesPartlyCoveredPixelsOnTheBackground) {
  const auto bg = at::tensor({0.9f, 0.1f, 0.3f});
  const auto out = recon::on_background(one_row(true), bg);
  const auto c = at::tensor({0.2f, 0.4f, 0.6f});
  const auto expected = at::stack({c, 0.25 * c + 0.75 * bg, bg}).view({1, 3, 3});
  EXPECT_TRUE(at::allclose(out, expected, 0, 1e-6)) << out;
  EXPECT_TRUE(at::allclose(recon::coverage(one_row(true)).view(-1), at::tensor({1.f, 0.25f, 0.f})));
}

TEST(TrainingData, WithoutAMatteTheMaskCutsTheSubjectOut) {
  const auto bg = at::tensor({0.9f, 0.1f, 0.3f});
  const auto v = one_row(false);
  const auto out = recon::on_background(v, bg);
  EXPECT_TRUE(at::allclose(out[0][0], v.rgb[0][0]));
  EXPECT_TRUE(at::allclose(out[0][1], bg));  // the partly covered pixel is background
  EXPECT_TRUE(at::allclose(out[0][2], bg));
  EXPECT_TRUE(at::equal(recon::coverage(v).view(-1), at::tensor({1.f, 0.f, 0.f})));
  EXPECT_TRUE(at::equal(recon::covered_labels(v), v.mask));
}

TEST(TrainingData, PartlyCoveredBackgroundPixelsTakeTheirNeighboursLabel) {
  auto v = square(9, 4, 5);  // a one-pixel column of lower at x = 4
  // Soft edges: coverage 0.3 one and two pixels to the left, and a stray covered pixel far away.
  v.alpha[0][3][0] = 0.3f;
  v.alpha[0][2][0] = 0.3f;
  v.alpha[0][0][0] = 0.3f;
  const auto labels = recon::covered_labels(v);
  EXPECT_EQ(labels[0][4].item<int64_t>(), kLower);
  EXPECT_EQ(labels[0][3].item<int64_t>(), kLower);
  EXPECT_EQ(labels[0][2].item<int64_t>(), kLower);
  EXPECT_EQ(labels[0][0].item<int64_t>(), 0);  // three pixels from the subject
  EXPECT_EQ(labels[0][5].item<int64_t>(), 0);  // uncovered
  EXPECT_EQ(labels[1][3].item<int64_t>(), 0);
  EXPECT_TRUE(at::equal(v.mask.slice(0, 1), labels.slice(0, 1)));
}

TEST(TrainingData, ResizingAveragesTheMatteWithTheColours) {
  auto v = square(4, 0, 1);  // the first column covered
  v.rgb.slice(1, 0, 1).fill_(0.2f);
  const auto half = recon::resize_view(v, 2);
  ASSERT_TRUE(half.alpha.defined());
  EXPECT_TRUE(at::allclose(half.alpha.view(-1), at::tensor({0.5f, 0.f, 0.5f, 0.f})));
  // Averaging on white commutes with compositing: 0.5·0.2 + 0.5·1.
  EXPECT_NEAR(half.rgb[0][0][0].item<float>(), 0.6f, 1e-6);
}

// Alpha channels that mark the masks' background transparent are a matte; an opaque alpha
// channel (a photo saved as RGBA) is ignored, so that the masks cut the subject out.
TEST(TrainingData, OnlyAnAlphaChannelThatMatchesTheMasksIsUsed) {
  for (const bool opaque : {false, true}) {
    test::TempDir dir;
    io::Dataset d;
    d.root = dir.path();
    d.labels = label_names();
    io::DatasetView dv;
    dv.camera = camera(8, 8);
    dv.image = "images/a.png";
    dv.mask = "masks/a.png";
    dv.split = "train";
    d.views.push_back(dv);
    auto mask = at::zeros({8, 8}, at::kByte);
    mask.slice(1, 2, 6).fill_(kSkin);
    auto rgba = at::full({8, 8, 4}, 0.5f);
    if (!opaque) rgba.select(2, 3).copy_((mask > 0).to(at::kFloat));
    io::write_png(dir / dv.image, rgba);
    io::write_label_png(dir / dv.mask, mask);
    io::Npz body;
    body.arrays["betas"] = at::zeros({10});
    io::write_npz(dir / "body.npz", body);
    io::write_scene_json(d);
    const auto data = recon::load_training_data(io::read_dataset(dir.path()), 0);
    const recon::View& v = data.train.front();
    EXPECT_EQ(v.alpha.defined(), !opaque);
    // The covered labels are made once, as covered_labels() makes them.
    ASSERT_TRUE(v.covered.defined());
    recon::View fresh = v;
    fresh.covered = at::Tensor();
    EXPECT_TRUE(at::equal(v.covered, recon::covered_labels(fresh)));
  }
}

TEST(TrainingData, LabelIndicatorsAreTheOneHotLabelsWithoutTheBackground) {
  const auto labels = at::randint(0, kNumLabels, {5, 7}, at::kLong);
  const auto indicators = recon::label_indicators(labels);
  EXPECT_EQ(indicators.sizes(), (std::vector<int64_t>{5, 7, kNumLabels - 1}));
  EXPECT_EQ(indicators.scalar_type(), at::kFloat);
  EXPECT_TRUE(at::equal(indicators, at::one_hot(labels, kNumLabels).slice(2, 1).to(at::kFloat)));
}

TEST(TrainingData, PixelFootprintIsTheMedianDepthOverFocalLength) {
  std::vector<recon::View> views(3);
  const double focals[] = {400, 100, 200};
  for (int i = 0; i < 3; ++i) {
    views[i].camera = camera(64, 64);
    views[i].camera.K[0] = focals[i];
  }
  const geometry::Vec3 point{0.1, 0.2, 0.3};
  const double depth = views[0].camera.to_camera(point).z;
  ASSERT_GT(depth, 0.5);
  EXPECT_NEAR(recon::pixel_footprint(views, point), depth / 200, 1e-12);
  views.pop_back();  // focals 400 and 100: the lower median
  EXPECT_NEAR(recon::pixel_footprint(views, point), depth / 400, 1e-12);
}

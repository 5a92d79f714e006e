#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/io/montage.h"

using namespace dama;

TEST(Montage, ColorizeUsesTheLabelColours) {
  at::Tensor labels = torch::tensor({0, 4, 6, 1}, torch::kByte).reshape({2, 2});
  const at::Tensor rgb = io::colorize_labels(labels);
  ASSERT_EQ(rgb.sizes(), (std::vector<int64_t>{2, 2, 3}));
  for (int k = 0; k < 3; ++k) {
    EXPECT_FLOAT_EQ(rgb[0][1][k].item<float>(), label_color(kUpper)[k] / 255.f);
    EXPECT_FLOAT_EQ(rgb[1][0][k].item<float>(), label_color(kOuter)[k] / 255.f);
  }
  labels[0][0] = kNumLabels;
  EXPECT_THROW(io::colorize_labels(labels), Error);
}

TEST(Montage, GridPlacesCellsRowMajorWithGaps) {
  const at::Tensor a = torch::zeros({2, 2, 3}), b = torch::full({2, 2, 1}, 0.5f);
  const at::Tensor c = torch::full({4, 4, 4}, 0.25f);
  const at::Tensor m = io::tile_images({a, b, c}, 2, 1.0, 1, 1.f);
  // Cells are 4×4 (the largest image), 2 columns, 2 rows, 1 pixel gaps.
  ASSERT_EQ(m.sizes(), (std::vector<int64_t>{9, 9, 3}));
  EXPECT_FLOAT_EQ(m[1][1][0].item<float>(), 0.f);    // a, centred in cell (0,0)
  EXPECT_FLOAT_EQ(m[0][0][0].item<float>(), 1.f);    // background around it
  EXPECT_FLOAT_EQ(m[4][4][0].item<float>(), 1.f);    // gap
  EXPECT_FLOAT_EQ(m[1][6][2].item<float>(), 0.5f);   // grey b repeated over RGB
  EXPECT_FLOAT_EQ(m[5][0][1].item<float>(), 0.25f);  // c, alpha dropped
  const at::Tensor half = io::tile_images({c}, 1, 0.5);
  ASSERT_EQ(half.sizes(), (std::vector<int64_t>{2, 2, 3}));
  EXPECT_FLOAT_EQ(half[1][1][0].item<float>(), 0.25f);
}

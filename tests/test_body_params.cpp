#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "dama/body/body_params.h"
#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "support/test_support.h"

using namespace dama::body;

namespace {

BodyParams sample() {
  at::manual_seed(5);
  BodyParams p;
  p.betas = at::randn({16});
  p.expression = at::randn({10});
  p.global_orient = at::randn({3});
  p.body_pose = at::randn({63});
  p.jaw_pose = at::randn({3});
  p.leye_pose = at::randn({3});
  p.reye_pose = at::randn({3});
  p.left_hand_pose = at::randn({45});
  p.right_hand_pose = at::randn({12});  // PCA coefficients
  p.transl = at::randn({3});
  p.gender = "female";
  return p;
}

void expect_same(const BodyParams& a, const BodyParams& b) {
  EXPECT_TRUE(at::allclose(a.betas, b.betas));
  EXPECT_TRUE(at::allclose(a.expression, b.expression));
  EXPECT_TRUE(at::allclose(a.global_orient, b.global_orient));
  EXPECT_TRUE(at::allclose(a.body_pose, b.body_pose));
  EXPECT_TRUE(at::allclose(a.jaw_pose, b.jaw_pose));
  EXPECT_TRUE(at::allclose(a.leye_pose, b.leye_pose));
  EXPECT_TRUE(at::allclose(a.reye_pose, b.reye_pose));
  EXPECT_TRUE(at::allclose(a.left_hand_pose, b.left_hand_pose));
  EXPECT_TRUE(at::allclose(a.right_hand_pose, b.right_hand_pose));
  EXPECT_TRUE(at::allclose(a.transl, b.transl));
  EXPECT_EQ(a.gender, b.gender);
}

}  // namespace

TEST(BodyParams, DefaultsAreZeroAndValid) {
  const BodyParams p;
  EXPECT_EQ(p.body_pose.numel(), 63);
  EXPECT_EQ(p.left_hand_pose.numel(), 45);
  EXPECT_FALSE(p.left_hand_is_pca());
  EXPECT_EQ(at::cat({p.betas, p.body_pose, p.transl}).abs().sum().item<float>(), 0.0f);
  p.validate("p");
}

TEST(BodyParams, NpzAndJsonRoundTrip) {
  dama::test::TempDir dir;
  const BodyParams p = sample();
  write_body_params(dir / "body.npz", p);
  expect_same(read_body_params(dir / "body.npz"), p);
  write_body_params(dir / "body.json", p);
  expect_same(read_body_params(dir / "body.json"), p);
  EXPECT_TRUE(read_body_params(dir / "body.npz").right_hand_is_pca());
}

TEST(BodyParams, ReadsNumpyFilesOfAnyShapeWithMissingKeysAsZeros) {
  dama::test::TempDir dir;
  const std::string file = (dir / "body.npz").string();
  std::string out;
  ASSERT_EQ(dama::test::run_python(R"(
import numpy as np
np.savez(')" + file + R"(', body_pose=np.arange(63, dtype=np.float64).reshape(1, 63) / 100,
         global_orient=np.array([[0.1, 0.2, 0.3]]), transl=np.ones((1, 3), np.float32),
         left_hand_pose=np.full((15, 3), 0.5), betas=np.arange(16, dtype=np.float32),
         gender=np.array('male'), extra=np.zeros(4))
)",
                                   &out),
            0)
      << out;
  const BodyParams p = read_body_params(dir / "body.npz");
  EXPECT_EQ(p.body_pose.dim(), 1);
  EXPECT_NEAR(p.body_pose[62].item<float>(), 0.62f, 1e-6);
  EXPECT_NEAR(p.global_orient[2].item<float>(), 0.3f, 1e-6);
  EXPECT_EQ(p.betas.numel(), 16);
  EXPECT_EQ(p.left_hand_pose.numel(), 45);
  EXPECT_EQ(p.jaw_pose.abs().sum().item<float>(), 0.0f);  // missing → zeros
  EXPECT_EQ(p.expression.abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(p.gender, "male");
}

TEST(BodyParams, BadInputNamesTheFileAndField) {
  dama::test::TempDir dir;
  const std::string file = (dir / "bad_pose.npz").string();
  std::string out;
  ASSERT_EQ(dama::test::run_python(
                "import numpy as np\nnp.savez('" + file + "', body_pose=np.zeros(60))", &out),
            0)
      << out;
  EXPECT_DAMA_ERROR(read_body_params(dir / "bad_pose.npz"), "bad_pose.npz");
  EXPECT_DAMA_ERROR(read_body_params(dir / "bad_pose.npz"), "body_pose");
  dama::write_file_atomic(dir / "bad.json", R"({"transl": [1, "x", 3]})");
  EXPECT_DAMA_ERROR(read_body_params(dir / "bad.json"), "bad.json");
  dama::write_file_atomic(dir / "nan.json", R"({"global_orient": [[0, 1, 2, 3]]})");
  EXPECT_DAMA_ERROR(read_body_params(dir / "nan.json"), "global_orient");
  EXPECT_DAMA_ERROR(read_body_params(dir / "body.txt"), "body.txt");
  EXPECT_DAMA_ERROR(read_body_params(dir / "absent.npz"), "absent.npz");
}

TEST(BodyParams, Pose165RoundTrip) {
  BodyParams p = sample();
  p.right_hand_pose = at::randn({45});
  const at::Tensor v = to_pose165(p);
  ASSERT_EQ(v.numel(), 165);
  EXPECT_TRUE(at::allclose(v.narrow(0, 3, 63), p.body_pose));
  EXPECT_TRUE(at::allclose(v.narrow(0, 66, 3), p.jaw_pose));
  EXPECT_TRUE(at::allclose(v.narrow(0, 120, 45), p.right_hand_pose));
  BodyParams back = from_pose165(v, p.transl, p.betas);
  back.expression = p.expression;
  back.gender = p.gender;
  expect_same(back, p);
  EXPECT_DAMA_ERROR(to_pose165(sample()), "hand pose");
  EXPECT_DAMA_ERROR(from_pose165(at::zeros({156})), "165");
}

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <cmath>

#include "dama/body/motion.h"
#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/io/npz.h"
#include "support/test_support.h"

using namespace dama::body;
using dama::geometry::axis_angle_to_matrix;

namespace {

// Geodesic angle between rotations given as axis-angle rows (...,3).
at::Tensor angle_between(const at::Tensor& a, const at::Tensor& b) {
  const at::Tensor Ra = axis_angle_to_matrix(a.to(at::kDouble));
  const at::Tensor Rb = axis_angle_to_matrix(b.to(at::kDouble));
  const at::Tensor tr = at::matmul(Ra.transpose(-1, -2), Rb).diagonal(0, -2, -1).sum(-1);
  return at::acos(((tr - 1) / 2).clamp(-1.0, 1.0));
}

void write(const std::string& script) {
  std::string out;
  ASSERT_EQ(
      dama::test::run_python("import numpy as np\nrng = np.random.default_rng(3)\n" + script, &out),
      0)
      << out;
}

}  // namespace

TEST(Motion, ReadsAmassSmplx) {
  dama::test::TempDir dir;
  const std::string f = (dir / "walk_stageii.npz").string();
  write(
      "poses = rng.normal(size=(12, 165)) * 0.3\n"
      "np.savez('" +
      f +
      "', poses=poses, trans=rng.normal(size=(12, 3)), betas=np.arange(16.0),"
      " mocap_frame_rate=np.array(120.0), gender=np.array('female'),"
      " surface_model_type=np.array('smplx'), root_orient=poses[:, :3])\n"
      "np.save('" +
      (dir / "poses.npy").string() + "', poses)\n");
  const Motion m = read_amass_motion(f);
  EXPECT_EQ(m.num_frames(), 12);
  EXPECT_EQ(m.fps, 120.0);
  EXPECT_EQ(m.gender, "female");
  EXPECT_EQ(m.source_layout, "smplx");
  EXPECT_EQ(m.betas.numel(), 16);
  const BodyParams p = m.frame(5);
  EXPECT_TRUE(at::allclose(p.body_pose, m.poses[5].narrow(0, 3, 63)));
  EXPECT_TRUE(at::allclose(p.left_hand_pose, m.poses[5].narrow(0, 75, 45)));
  EXPECT_TRUE(at::allclose(p.transl, m.trans[5]));
  EXPECT_DAMA_ERROR(m.frame(12), "walk_stageii.npz");
}

TEST(Motion, MapsSmplhHandsAndZeroesJawAndEyes) {
  dama::test::TempDir dir;
  const std::string f = (dir / "smplh_poses.npz").string();
  write("np.savez('" + f +
        "', poses=rng.normal(size=(4, 156)), trans=np.zeros((4, 3)),"
        " betas=np.zeros(16), mocap_framerate=np.array(60.0), gender=np.array(b'male'),"
        " dmpls=np.zeros((4, 8)))\n");
  const Motion m = read_amass_motion(f);
  EXPECT_EQ(m.source_layout, "smplh");
  EXPECT_EQ(m.fps, 60.0);
  EXPECT_EQ(m.gender, "male");
  ASSERT_EQ(m.poses.size(1), 165);
  // numpy's own concatenation: SMPL-X [0,66) = SMPL+H [0,66); [66,75) = 0; [75,165) = [66,156).
  const std::string expected = (dir / "expected.npy").string();
  write("p = np.load('" + f +
        "')['poses']\n"
        "np.save('" +
        expected + "', np.concatenate([p[:, :66], np.zeros((4, 9)), p[:, 66:]], 1))\n");
  EXPECT_TRUE(at::allclose(m.poses, dama::io::read_npy(expected).to(at::kFloat)));
  const BodyParams p = m.frame(2);
  EXPECT_EQ(p.jaw_pose.abs().sum().item<float>(), 0.0f);
}

TEST(Motion, BadFilesNameTheFile) {
  dama::test::TempDir dir;
  const std::string no_rate = (dir / "no_rate.npz").string();
  const std::string bad_width = (dir / "bad_width.npz").string();
  write("np.savez('" + no_rate +
        "', poses=np.zeros((3, 165)))\n"
        "np.savez('" +
        bad_width + "', poses=np.zeros((3, 72)), mocap_frame_rate=30.0)\n");
  EXPECT_DAMA_ERROR(read_amass_motion(no_rate), "no_rate.npz");
  EXPECT_DAMA_ERROR(read_amass_motion(no_rate), "mocap_frame_rate");
  EXPECT_DAMA_ERROR(read_amass_motion(bad_width), "bad_width.npz");
  EXPECT_DAMA_ERROR(read_amass_motion(dir / "missing.npz"), "missing.npz");
}

TEST(Motion, ResampleSlerpsRotationsAndLerpsTranslation) {
  at::manual_seed(8);
  Motion m;
  m.poses = at::randn({9, 165}) * 0.6;
  m.trans = at::randn({9, 3});
  m.betas = at::zeros({10});
  m.fps = 120;
  // Down-sampling 120 → 30 picks every fourth frame.
  const Motion down = resample_motion(m, 30);
  ASSERT_EQ(down.num_frames(), 3);
  EXPECT_EQ(down.fps, 30);
  for (int64_t k = 0; k < 3; ++k) {
    EXPECT_LT(angle_between(down.poses[k].view({55, 3}), m.poses[4 * k].view({55, 3}))
                  .max()
                  .item<double>(),
              1e-5);
    EXPECT_TRUE(at::allclose(down.trans[k], m.trans[4 * k], 1e-6, 1e-6));
  }
  // Up-sampling 120 → 240: odd frames lie halfway along the geodesic.
  const Motion up = resample_motion(m, 240);
  ASSERT_EQ(up.num_frames(), 17);
  const at::Tensor a = m.poses[3].view({55, 3}), b = m.poses[4].view({55, 3});
  const at::Tensor mid = up.poses[7].view({55, 3});
  const at::Tensor ab = angle_between(a, b);
  EXPECT_TRUE(at::allclose(angle_between(a, mid), ab / 2, 1e-5, 1e-5));
  EXPECT_TRUE(at::allclose(angle_between(mid, b), ab / 2, 1e-5, 1e-5));
  EXPECT_TRUE(at::allclose(up.trans[7], 0.5 * (m.trans[3] + m.trans[4]), 1e-6, 1e-6));
  EXPECT_DAMA_ERROR(resample_motion(m, 0), "fps");
}

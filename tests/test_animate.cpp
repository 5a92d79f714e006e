#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>

#include "dama/animate/animate.h"
#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/io/npz.h"
#include "support/avatar_fixture.h"
#include "support/test_support.h"

using namespace dama;
using test::dressed_avatar;
using test::small_rig;
namespace fs = std::filesystem;

namespace {

// T-pose (the built-in body's arms-out rest pose) → both elbows bent by up to 120°.
std::vector<body::BodyParams> elbow_bend(int frames) {
  std::vector<body::BodyParams> out;
  for (int i = 0; i < frames; ++i) {
    body::BodyParams p;
    const float angle = 2.1f * static_cast<float>(i) / static_cast<float>(frames - 1);
    auto pose = p.body_pose.view({21, 3});
    pose[17][1] = angle;          // left elbow (joint 18)
    pose[18][1] = -angle;         // right elbow (joint 19)
    pose[15][2] = -0.3f * angle;  // shoulders come down a little too
    pose[16][2] = 0.3f * angle;
    out.push_back(p);
  }
  return out;
}

// From the rest pose to `frames` poses that press body parts together: the thighs rotated
// towards each other (hip adduction) and the arms brought down against the torso.
std::vector<body::BodyParams> press_together(int frames, float hip, float shoulder) {
  std::vector<body::BodyParams> out;
  for (int i = 0; i < frames; ++i) {
    body::BodyParams p;
    const float t = static_cast<float>(i) / static_cast<float>(frames - 1);
    auto pose = p.body_pose.view({21, 3});
    pose[0][2] = -hip * t;        // left hip (joint 1)
    pose[1][2] = hip * t;         // right hip (joint 2)
    pose[15][2] = -shoulder * t;  // left shoulder (joint 16)
    pose[16][2] = shoulder * t;   // right shoulder (joint 17)
    out.push_back(p);
  }
  return out;
}

}  // namespace

// Poses `seq` a three-layer avatar frame by frame; returns the Gaussians inside the body (both
// readings, summed over frames) as they are and after animate's per-frame clearance, which must
// hold the layer order and leave a frame with nothing pressed in untouched.
std::pair<std::int64_t, std::int64_t> inside_as_is_and_kept_clear(
    const std::vector<body::BodyParams>& poses) {
  const auto a = dressed_avatar({"skin", "lower", "upper"});
  const auto seq = animate::make_pose_sequence(poses, 30, a.body.params, "press");
  std::int64_t as_is = 0, kept_clear = 0;
  for (std::size_t i = 0; i < seq.frames.size(); ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const model::PosedRig posed = model::pose_rig(small_rig(), seq.frames[i]);
    const eval::PoseCheck raw = eval::check_pose(a, small_rig(), posed);
    as_is += raw.body_exact.penetrating + raw.body_paper.penetrating;
    const animate::PosedAvatar frame = animate::pose_avatar(a, posed);
    const eval::PoseCheck c = eval::check_pose(frame.avatar, small_rig(), posed);
    EXPECT_EQ(c.body_exact.penetrating, 0);
    EXPECT_EQ(c.body_paper.penetrating, 0);
    kept_clear += c.body_exact.penetrating + c.body_paper.penetrating;
    EXPECT_DOUBLE_EQ(c.worst_layer_offset_violation(), 0.0);
    if (frame.lowered == 0) {
      for (std::size_t l = 0; l < a.layers.size(); ++l) {
        EXPECT_TRUE(torch::equal(frame.avatar.layers[l].gaussians.offset_raw,
                                 a.layers[l].gaussians.offset_raw));
      }
    }
  }
  std::printf("Gaussians inside (both readings, all frames) as is: %lld, kept clear: %lld\n",
              static_cast<long long>(as_is), static_cast<long long>(kept_clear));
  return {as_is, kept_clear};
}

TEST(Animate, ClosingTheLegsKeepsEveryGaussianOutOfTheBody) {
  const auto [as_is, kept_clear] = inside_as_is_and_kept_clear(press_together(4, 0.06f, 0.f));
  EXPECT_GT(as_is, 0);  // the pose does press garments into the other thigh
  EXPECT_EQ(kept_clear, 0);
}

TEST(Animate, ArmsAgainstTheTorsoKeepEveryGaussianOutOfTheBody) {
  const auto [as_is, kept_clear] = inside_as_is_and_kept_clear(press_together(4, 0.f, 1.45f));
  EXPECT_GT(as_is, 0);
  EXPECT_EQ(kept_clear, 0);
}

TEST(Animate, ElbowBendKeepsEveryLayerOutsideTheBodyAndInOrder) {
  const auto a = dressed_avatar();
  const auto seq = animate::make_pose_sequence(elbow_bend(6), 30, a.body.params, "elbow bend");
  const at::Tensor rest_offsets =
      model::offsets(a.layers[1].gaussians, model::pose_rig(small_rig(), seq.frames[0]).surface);
  for (std::size_t i = 0; i < seq.frames.size(); ++i) {
    const model::PosedRig posed = model::pose_rig(small_rig(), seq.frames[i]);
    const eval::PoseCheck c = eval::check_pose(a, small_rig(), posed);
    SCOPED_TRACE("frame " + std::to_string(i));
    EXPECT_GT(c.body_exact.points, 8000);
    EXPECT_EQ(c.body_exact.penetrating, 0);
    EXPECT_EQ(c.body_paper.penetrating, 0);
    EXPECT_DOUBLE_EQ(c.worst_layer_offset_violation(), 0.0);
    // Offsets above δ_min are the avatar's own in every pose.
    const auto& g = a.layers[1].gaussians;
    const at::Tensor own =
        model::offsets(g, posed.surface) - posed.surface.delta_min.index_select(0, g.face_id);
    const at::Tensor own_rest =
        rest_offsets -
        model::pose_rig(small_rig(), seq.frames[0]).surface.delta_min.index_select(0, g.face_id);
    EXPECT_TRUE(torch::allclose(own, own_rest, 1e-6, 1e-7));
  }
  // The bend really moves the forearms: the left hand's Gaussians travel > 10 cm.
  const auto first =
      model::means(a.layers[0].gaussians, model::pose_rig(small_rig(), seq.frames[0]).surface);
  const auto last =
      model::means(a.layers[0].gaussians, model::pose_rig(small_rig(), seq.frames.back()).surface);
  EXPECT_GT((last - first).norm(2, 1).max().item<double>(), 0.1);
}

TEST(Animate, WritesFramesChecksAndResumes) {
  test::TempDir dir;
  const auto a = dressed_avatar();
  const auto seq = animate::make_pose_sequence(elbow_bend(3), 10, a.body.params, "elbow bend");
  animate::AnimateOptions o;
  o.out = dir.path();
  o.camera.view.width = o.camera.view.height = 48;
  o.camera.orbit_turns = 0.5;
  o.write_splats = true;
  o.video = false;
  const auto r = animate::animate(a, small_rig(), seq, o);
  ASSERT_EQ(r.frames.size(), 3u);
  EXPECT_EQ(r.worst_body_exact, 0.0);
  for (const char* f :
       {"frames/frame_00000.png", "frames/frame_00002.png", "checks/frame_00001.json",
        "splats/frame_00002/full.ply", "splats/frame_00002/outer.ply", "animation.json"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  const auto before = fs::last_write_time(dir / "frames/frame_00001.png");
  o.resume = true;
  const auto again = animate::animate(a, small_rig(), seq, o);
  EXPECT_EQ(fs::last_write_time(dir / "frames/frame_00001.png"), before);
  EXPECT_EQ(again.frames[1].body_exact, r.frames[1].body_exact);
  EXPECT_EQ(again.frames[2].layer_offset, r.frames[2].layer_offset);
}

TEST(Animate, ReadsAmassMotionsWithRangesAndZUp) {
  test::TempDir dir;
  const int T = 20;
  io::Npz npz;
  auto poses = torch::zeros({T, 165});
  poses.select(1, 0).fill_(static_cast<float>(M_PI / 2));  // standing upright in a z-up world
  auto trans = torch::zeros({T, 3});
  trans.select(1, 2).copy_(torch::linspace(1.0, 2.9, T));  // rising along z by 0.1 m a frame
  trans.select(1, 0).fill_(5.0);
  npz.arrays["poses"] = poses.to(torch::kDouble);
  npz.arrays["trans"] = trans.to(torch::kDouble);
  npz.arrays["betas"] = torch::zeros({16}, torch::kDouble);
  npz.arrays["mocap_frame_rate"] = torch::tensor(60.0, torch::kDouble);
  io::write_npz(dir / "walk_stageii.npz", npz);

  body::BodyParams avatar;
  avatar.transl = torch::tensor({0.1f, 0.2f, 0.3f});
  avatar.betas = torch::tensor({0.5f, 0.f, 0.f, 0.f});
  animate::SequenceOptions o;
  o.frames = animate::parse_frame_range("2:12:5");
  const auto seq = animate::load_pose_sequence(dir / "walk_stageii.npz", o, avatar);
  ASSERT_EQ(seq.frames.size(), 2u);
  EXPECT_EQ(seq.frame_ids, (std::vector<std::int64_t>{2, 7}));
  EXPECT_DOUBLE_EQ(seq.fps, 12.0);
  EXPECT_LT(seq.frames[1].global_orient.abs().max().item<float>(), 1e-5);  // upright in y-up
  EXPECT_TRUE(torch::allclose(seq.frames[0].transl, avatar.transl));
  EXPECT_TRUE(torch::allclose(seq.frames[1].transl, avatar.transl + torch::tensor({0.f, 0.5f, 0.f}),
                              1e-5, 1e-5));
  EXPECT_TRUE(torch::equal(seq.frames[1].betas, avatar.betas));

  o.fps = 30;
  o.frames = {};
  EXPECT_EQ(animate::load_pose_sequence(dir / "walk_stageii.npz", o, avatar).frames.size(), 10u);

  o.frames = animate::parse_frame_range("25:");
  EXPECT_DAMA_ERROR(animate::load_pose_sequence(dir / "walk_stageii.npz", o, avatar),
                    "walk_stageii.npz");
  EXPECT_DAMA_ERROR(animate::load_pose_sequence(dir / "missing.npz", {}, avatar), "missing.npz");
}

TEST(Animate, FrameRangeParsing) {
  const auto r = animate::parse_frame_range("3:40:2");
  EXPECT_EQ(r.start, 3);
  EXPECT_EQ(r.stop, 40);
  EXPECT_EQ(r.step, 2);
  EXPECT_EQ(animate::parse_frame_range("7").stop, 8);
  EXPECT_EQ(animate::parse_frame_range("7:").stop, -1);
  EXPECT_EQ(animate::parse_frame_range("::4").step, 4);
  EXPECT_DAMA_ERROR(animate::parse_frame_range("a:b"), "frame range");
  EXPECT_DAMA_ERROR(animate::parse_frame_range("5:3"), "0 ≤ a < b");
  EXPECT_DAMA_ERROR(animate::parse_frame_range("0:4:0"), "step");
}

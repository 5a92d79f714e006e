// The avatar applications through the command line: list layers, transfer a garment with
// previews, reorder, garment meshes, animate with an AMASS-layout motion, and the refusals.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "dama/compose/layers.h"
#include "dama/core/atomic_write.h"
#include "dama/io/npz.h"
#include "support/avatar_fixture.h"
#include "support/test_support.h"

using namespace dama;
namespace fs = std::filesystem;

namespace {

const std::string kDama = test::dama_binary();

// Exit status of `dama --quiet <args>`; its output goes to *output when given.
int run(const std::string& args, std::string* output = nullptr) {
  const test::TempDir log_dir("dama_cli_log");
  const fs::path log = log_dir / "out.txt";
  const int status =
      std::system((kDama + " --quiet " + args + " > " + log.string() + " 2>&1").c_str());
  if (output) {
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    *output = ss.str();
  }
  return status;
}

void write_motion(const fs::path& path, int frames) {
  io::Npz npz;
  auto poses = torch::zeros({frames, 165}, torch::kDouble);
  poses.select(1, 0).fill_(M_PI / 2);
  poses.select(1, 18 * 3 + 1).copy_(torch::linspace(0, 1.5, frames));  // left elbow bends
  npz.arrays["poses"] = poses;
  npz.arrays["trans"] = torch::zeros({frames, 3}, torch::kDouble);
  npz.arrays["mocap_frame_rate"] = torch::tensor(30.0, torch::kDouble);
  io::write_npz(path, npz);
}

}  // namespace

TEST(ComposeEndToEnd, TransferReorderAnimateFromTheCommandLine) {
  test::TempDir dir;
  const auto source = test::dressed_avatar({"skin", "upper", "outer"});
  auto target = test::dressed_avatar({"skin", "upper"});
  target.body.params.betas = torch::tensor({0.5f, 0.3f, 0.f, 0.f});
  avatar::save_avatar(dir / "a", source);
  avatar::save_avatar(dir / "b", target);
  std::string out;

  ASSERT_EQ(run("layers --avatar " + (dir / "b").string(), &out), 0) << out;
  EXPECT_NE(out.find("upper"), std::string::npos) << out;

  const std::string transfer = "transfer --from " + (dir / "a").string() + " --layer outer --to " +
                               (dir / "b").string() + " --out " + (dir / "c").string() +
                               " --iterations 4 --views 2 --res 32";
  ASSERT_EQ(run(transfer + " --previews " + (dir / "previews").string(), &out), 0) << out;
  for (const char* f :
       {"c/avatar.json", "c/layers/outer.npz", "c/compose.json", "c/export/posed/full.ply",
        "previews/naive_front.png", "previews/stacked_back.png", "previews/refined_front.png"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  const auto c = avatar::load_avatar(dir / "c");
  ASSERT_EQ(c.layers.size(), 3u);
  EXPECT_EQ(c.layers[2].name, "outer");
  const Json report = read_json(dir / "c" / "compose.json");
  EXPECT_EQ(report["result"]["check"]["body_penetration_exact"]["penetrating"], 0);

  // The same command again must not overwrite the result.
  EXPECT_NE(run(transfer, &out), 0);
  EXPECT_NE(out.find("--overwrite"), std::string::npos) << out;

  ASSERT_EQ(run("layers --avatar " + (dir / "c").string() + " --order outer,upper --out " +
                    (dir / "d").string(),
                &out),
            0)
      << out;
  const auto d = avatar::load_avatar(dir / "d");
  EXPECT_EQ(d.layers[1].name, "outer");
  EXPECT_EQ(d.layers[2].name, "upper");
  EXPECT_NE(run("layers --avatar " + (dir / "c").string() + " --order shirt --out " +
                    (dir / "e").string(),
                &out),
            0);
  EXPECT_NE(out.find("no layer 'shirt'"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir / "e"));

  ASSERT_EQ(
      run("mesh --avatar " + (dir / "d").string() + " --glb --out " + (dir / "meshes").string(),
          &out),
      0)
      << out;
  for (const char* f : {"meshes/upper.obj", "meshes/outer.ply", "meshes/outer.glb",
                        "meshes/body.obj", "meshes/report.json"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  // A second run replaces its own previous set whole (without --glb: no .glb is left over) but
  // refuses a folder holding anything else, before any work.
  ASSERT_EQ(
      run("mesh --avatar " + (dir / "d").string() + " --out " + (dir / "meshes").string(), &out), 0)
      << out;
  EXPECT_FALSE(fs::exists(dir / "meshes/outer.glb"));
  EXPECT_TRUE(fs::exists(dir / "meshes/outer.obj"));
  write_file_atomic(dir / "mine/notes.txt", "keep");
  EXPECT_NE(
      run("mesh --avatar " + (dir / "d").string() + " --out " + (dir / "mine").string(), &out), 0);
  EXPECT_NE(out.find("other than a previous dama mesh output"), std::string::npos) << out;
  EXPECT_EQ(read_file(dir / "mine/notes.txt"), "keep");

  write_motion(dir / "motion.npz", 6);
  ASSERT_EQ(run("animate --avatar " + (dir / "d").string() + " --motion " +
                    (dir / "motion.npz").string() + " --out " + (dir / "anim").string() +
                    " --frames 0:6:2 --res 32 --no-video",
                &out),
            0)
      << out;
  const Json anim = read_json(dir / "anim" / "animation.json");
  EXPECT_EQ(anim["frames"], 3);
  EXPECT_EQ(anim["worst_body_penetration_exact_percent"], 0.0);
  EXPECT_EQ(anim["worst_layer_offset_violation_percent"], 0.0);
  EXPECT_TRUE(fs::exists(dir / "anim" / "frames" / "frame_00002.png"));
  const std::string again = "animate --avatar " + (dir / "d").string() + " --motion " +
                            (dir / "motion.npz").string() + " --out " + (dir / "anim").string() +
                            " --frames 0:6:2 --res 32 --no-video";
  EXPECT_NE(run(again, &out), 0) << "an existing animation is not overwritten frame by frame";
  EXPECT_NE(out.find("--resume"), std::string::npos) << out;
  ASSERT_EQ(run(again + " --resume", &out), 0) << out;
  EXPECT_NE(run("animate --avatar " + (dir / "d").string() + " --motion " +
                    (dir / "nope.npz").string() + " --out " + (dir / "anim2").string(),
                &out),
            0);
  EXPECT_NE(out.find("nope.npz"), std::string::npos) << out;
}

// The whole pipeline through the command line, on a tiny synthetic scene: synth → reconstruct
// (test preset) → eval, and a run killed mid-stage then resumed, which must reproduce the
// uninterrupted run's files exactly.
#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <thread>

#include "dama/avatar/avatar_render.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/io/dataset.h"
#include "dama/render/mesh_renderer.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

const std::string kDama = test::dama_binary();

int run(const std::string& args) {
  return std::system((kDama + " --quiet " + args + " > /dev/null 2>&1").c_str());
}

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// One tiny scene and one uninterrupted reconstruction, shared by the checks below.
struct Pipeline {
  test::TempDir dir{"dama_e2e"};
  fs::path data = dir / "data", avatar = dir / "avatar", config = dir / "config.json";
  Pipeline() {
    // No fitting noise: the label-lifting check below measures lifting, not the body fit.
    EXPECT_EQ(run("synth --subject 1 --res 256 --train-views 6 --test-views 2 --samples 3000 "
                  "--fit-noise-deg 0 --fit-noise-shape 0 --fit-noise-transl 0 --out " +
                  data.string()),
              0);
    // At 96² (the preset's) a one-pixel rasterizer filter is a large share of an arm's width.
    std::ofstream(config) << R"({"resolution": 256})";
    // The reconstruction must not need the ground truth: it is out of the dataset meanwhile.
    fs::rename(data / "gt", dir / "gt_hidden");
    EXPECT_EQ(run("reconstruct --preset test --config " + config.string() + " --data " +
                  data.string() + " --out " + avatar.string()),
              0);
    fs::rename(dir / "gt_hidden", data / "gt");
  }
};

void expect_complete_avatar_with_lifted_labels(const Pipeline& p) {
  for (const char* f : {"avatar.json", "config.json", "body.npz", "summary.json",
                        "export/posed/full.ply", "export/canonical/full.ply",
                        "renders/test_000_full.png", "face_labels.npz", "body_given.npz"}) {
    EXPECT_TRUE(fs::exists(p.avatar / f)) << f;
  }
  const Json summary = read_json(p.avatar / "summary.json");
  // Labels where the body is seen, and over whole images (which also counts the gap between
  // loose garment silhouettes and the body-tight stage-1 Gaussians); per face in eval below.
  EXPECT_GE(summary.at("stage1_train_view_miou_on_body").get<double>(), 0.9);
  EXPECT_GE(summary.at("stage1_train_view_miou").get<double>(), 0.8);
}

void expect_no_penetration(const Pipeline& p) {
  const fs::path metrics = p.dir / "metrics.json";
  ASSERT_EQ(run("eval --avatar " + p.avatar.string() + " --data " + p.data.string() + " --out " +
                metrics.string()),
            0);
  const Json m = read_json(metrics);
  EXPECT_EQ(m.at("penetration_paper").at("penetrating").get<int64_t>(), 0);
  EXPECT_EQ(m.at("penetration_exact").at("penetrating").get<int64_t>(), 0);
  EXPECT_GT(m.at("penetration_paper").at("points").get<int64_t>(), 1000);
  EXPECT_GT(m.at("psnr").get<double>(), 15.0);
  EXPECT_EQ(m.at("lpips").get<std::string>(), "n/a (no LPIPS weights)");
  EXPECT_GE(m.at("face_label_miou").at("stage1").get<double>(), 0.9);
  EXPECT_GE(m.at("face_label_miou").at("stage2").get<double>(), 0.9);
  // Per label: IoU and true pixels; their mean over the labels that occur is mIoU.
  double iou_sum = 0;
  int labels = 0;
  for (const auto& [name, label] : m.at("labels").items()) {
    if (label.at("iou").is_null()) continue;
    iou_sum += label.at("iou").get<double>();
    ++labels;
  }
  ASSERT_GT(labels, 2);
  EXPECT_GT(m.at("labels").at("skin").at("truth_pixels").get<int64_t>(), 100);
  EXPECT_NEAR(iou_sum / labels, m.at("miou").get<double>(), 1e-9);
  for (const auto& [name, layer] : m.at("layers").items()) {
    EXPECT_EQ(layer.at("order_violation_percent").get<double>(), 0.0) << name;
    EXPECT_GT(layer.at("offset_error").at("measured").get<int64_t>(), 0) << name;
    // Against the layer's part a view sees, as well as against the whole layer.
    EXPECT_GT(layer.at("chamfer_visible").at("mean_mm").get<double>(), 0.0) << name;
    EXPECT_GT(layer.at("chamfer").at("mean_mm").get<double>(), 0.0) << name;
  }
  // Garments start at the visual hull and end near their surface, not glued to the body.
  EXPECT_LT(m.at("garment_offset_error").at("median_abs_mm").get<double>(), 8.0);
  EXPECT_TRUE(fs::exists(p.avatar / "offset_error.png"));
  // The data's fit is exact; refining it must not make it worse than a few millimetres.
  EXPECT_LT(m.at("body_error").at("given").at("joint_mm").get<double>(), 0.01);
  EXPECT_LT(m.at("body_error").at("refined").at("joint_mm").get<double>(), 6.0);
}

// Removing any garment leaves skin, not background, inside the body's silhouette (eroded by a
// pixel) in every test view.
void expect_no_hole_where_a_garment_was(const Pipeline& p) {
  const avatar::LayeredAvatar full = avatar::load_avatar(p.avatar);
  const model::PosedRig posed =
      model::pose_rig(avatar::make_rig(full.body, "avatar"), full.body.params);
  const io::Dataset data = io::read_dataset(p.data);
  int removed = 0;
  for (const auto& layer : full.layers) {
    if (!is_garment(layer.label)) continue;
    avatar::LayeredAvatar a = full;
    a.layers.erase(a.layers.begin() + a.find(layer.name));
    std::int64_t holes = 0, inside_pixels = 0;
    for (int v : data.split_indices("test")) {
      const auto& cam = data.views[v].camera;
      const auto r = avatar::render_avatar(a, posed.surface, cam);
      render::MeshRenderInput body;
      body.vertices = posed.surface.vertices;
      body.faces = posed.surface.faces;
      const auto inside = (render::render_mesh(body, cam).face_id >= 0).to(at::kFloat);
      const auto eroded =
          -at::max_pool2d(-inside.view({1, 1, cam.height, cam.width}), {3, 3}, {1, 1}, {1, 1})
               .view({cam.height, cam.width});
      holes += ((eroded > 0.5) & (r.alpha.squeeze(2) < 0.5)).sum().item<std::int64_t>();
      inside_pixels += (eroded > 0.5).sum().item<std::int64_t>();
    }
    EXPECT_EQ(holes, 0) << "without " << layer.name << ", of " << inside_pixels << " pixels";
    ++removed;
  }
  EXPECT_GE(removed, 2);
}

// Resuming does not depend on the resolution or the iteration counts: a short run at 64² is
// its reference, not the 256² avatar above (which would double this test's time). Its joint
// step refines the body as well.
void expect_killed_run_resumes_to_the_same_avatar(const Pipeline& p) {
  const fs::path config = p.dir / "resume_config.json", reference = p.dir / "reference";
  std::ofstream(config) << R"({"resolution": 64, "checkpoint_every": 5,
      "stage1": {"iterations": 60, "body_iterations": 20},
      "stage3": {"iterations_per_layer": 15, "joint_iterations": 10, "joint_body": true}})";
  const std::string args =
      " --preset test --config " + config.string() + " --data " + p.data.string() + " --out ";
  ASSERT_EQ(run("reconstruct" + args + reference.string()), 0);
  const fs::path out = p.dir / "resumed";
  const std::string cmd = kDama + " --quiet reconstruct" + args + out.string();
  const fs::path pid_file = p.dir / "pid";
  ASSERT_EQ(std::system((cmd + " > /dev/null 2>&1 & echo $! > " + pid_file.string()).c_str()), 0);
  // Kill it (SIGKILL, no clean-up) as soon as stage 1 has written its first checkpoint.
  const fs::path checkpoint = out / "checkpoints" / "stage1.pt";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  while (!fs::exists(checkpoint) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const int pid = std::stoi(bytes_of(pid_file));
  kill(pid, SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ASSERT_TRUE(fs::exists(checkpoint));
  ASSERT_FALSE(fs::exists(out / "checkpoints" / "stage1.done.pt")) << "killed too late";
  ASSERT_FALSE(fs::exists(out / "avatar.json"));

  EXPECT_NE(run("reconstruct --preset test --data " + p.data.string() + " --out " + out.string()),
            0)
      << "a second run without --resume must refuse to mix with the first";
  ASSERT_EQ(run("reconstruct --resume" + args + out.string()), 0);
  int compared = 0;
  for (const auto& e : fs::directory_iterator(reference / "layers")) {
    EXPECT_EQ(bytes_of(e.path()), bytes_of(out / "layers" / e.path().filename()))
        << e.path().filename();
    ++compared;
  }
  EXPECT_GE(compared, 3);
  // The joint step moved the body (stage3.joint_body), resumed to the same body.
  EXPECT_EQ(bytes_of(reference / "body.npz"), bytes_of(out / "body.npz"));
}

}  // namespace

// One test (CTest runs each test in its own process): the scene and the reference run are
// shared by the three checks.
TEST(EndToEnd, SynthReconstructEvaluateAndResume) {
  const Pipeline p;
  ASSERT_FALSE(HasFailure());
  {
    SCOPED_TRACE("avatar and label lifting");
    expect_complete_avatar_with_lifted_labels(p);
  }
  {
    SCOPED_TRACE("evaluation");
    expect_no_penetration(p);
  }
  {
    SCOPED_TRACE("garment removal");
    expect_no_hole_where_a_garment_was(p);
  }
  {
    SCOPED_TRACE("kill and resume");
    expect_killed_run_resumes_to_the_same_avatar(p);
  }
}

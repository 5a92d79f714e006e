// `dama import` through the command line, on to reconstruction and evaluation: a subject
// exported by `dama synth --export-glb` is imported (body fitted from nothing), reconstructed at
// the test preset and evaluated against the imported ground truth, with no Gaussian inside the
// fitted body.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "dama/core/json.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

int run(const std::string& args) {
  return std::system((test::dama_binary() + " --quiet " + args + " > /dev/null 2>&1").c_str());
}

}  // namespace

TEST(ImportEndToEnd, ImportReconstructEvaluateWithNoPenetration) {
  test::TempDir dir("dama_import_e2e");
  const std::string views = " --res 64 --train-views 6 --test-views 2 --samples 3000 ";
  ASSERT_EQ(run("synth --subject 0 --export-glb --fit-noise-deg 0 --fit-noise-shape 0 "
                "--fit-noise-transl 0 --body-faces 12000" +
                views + "--out " + (dir / "synth").string()),
            0);
  ASSERT_EQ(run("import --mesh " + (dir / "synth" / "subject.glb").string() + views +
                "--fit-iterations 150 --body-faces 12000 --out " + (dir / "data").string()),
            0);
  const Json fit = read_json(dir / "data" / "fit.json");
  EXPECT_EQ(fit.at("verdict").get<std::string>(), "good");
  EXPECT_LT(fit.at("skin_to_body_mean_mm").get<double>(), 5.0);

  // Stage 3 at a third of the test preset's iterations: the checks below do not need more.
  std::ofstream(dir / "config.json")
      << R"({"resolution": 64, "builtin_faces": 12000, "stage1": {"body_iterations": 30},
            "stage3": {"iterations_per_layer": 15, "joint_iterations": 10}})";
  ASSERT_EQ(run("reconstruct --preset test --config " + (dir / "config.json").string() +
                " --data " + (dir / "data").string() + " --out " + (dir / "avatar").string()),
            0);
  ASSERT_EQ(run("eval --avatar " + (dir / "avatar").string() + " --data " +
                (dir / "data").string() + " --out " + (dir / "metrics.json").string()),
            0);
  const Json m = read_json(dir / "metrics.json");
  EXPECT_EQ(m.at("penetration_paper").at("penetrating").get<int64_t>(), 0);
  EXPECT_EQ(m.at("penetration_exact").at("penetrating").get<int64_t>(), 0);
  EXPECT_GT(m.at("penetration_paper").at("points").get<int64_t>(), 1000);
  EXPECT_GT(m.at("psnr").get<double>(), 16.0);
  EXPECT_GE(m.at("face_label_miou").at("stage2").get<double>(), 0.7);
  EXPECT_TRUE(m.at("body_error").at("given").is_null()) << "an imported subject has no true body";
}

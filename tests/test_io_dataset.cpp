// The dataset directory: write/read round trip and every validation rule of read_dataset.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <limits>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

constexpr int kW = 16;
constexpr int kH = 12;

at::Tensor random_rgb(int seed, int channels = 3) {
  at::manual_seed(seed);
  return at::randint(0, 256, {kH, kW, channels}, at::kLong).to(at::kFloat) / 255.0f;
}

at::Tensor random_mask(int seed, int labels) {
  at::manual_seed(seed);
  return at::randint(0, labels, {kH, kW}, at::kLong).to(at::kByte);
}

// A valid dataset: three orbit views (two train with masks, one test without), the first
// image RGBA, all seven labels, and a body.npz.
io::Dataset make_dataset(const fs::path& root) {
  geometry::OrbitSpec orbit;
  orbit.count = 3;
  orbit.width = kW;
  orbit.height = kH;
  orbit.radius = 2.0;
  orbit.elevation_deg = 10.0;
  const auto cams = geometry::orbit_cameras(orbit);
  io::Dataset d;
  d.root = root;
  d.labels = label_names();
  for (int i = 0; i < 3; ++i) {
    io::DatasetView v;
    v.camera = cams[i];
    v.image = "images/" + cams[i].name + ".png";
    v.split = i < 2 ? "train" : "test";
    io::write_png(root / v.image, random_rgb(i, i == 0 ? 4 : 3));
    if (i < 2) {
      v.mask = "masks/" + cams[i].name + ".png";
      io::write_label_png(root / v.mask, random_mask(10 + i, kNumLabels));
    }
    d.views.push_back(v);
  }
  io::Npz body;
  body.arrays["betas"] = at::zeros({10});
  io::write_npz(root / "body.npz", body);
  io::write_scene_json(d);
  return d;
}

Json scene(const fs::path& root) {
  return read_json(root / "scene.json");
}
void set_scene(const fs::path& root, const Json& j) {
  write_json(root / "scene.json", j);
}

}  // namespace

TEST(Dataset, RoundTrip) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  const io::Dataset back = io::read_dataset(dir.path());
  EXPECT_EQ(back.version, 1);
  EXPECT_EQ(back.labels, label_names());
  ASSERT_EQ(back.views.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back.views[i].camera.name, d.views[i].camera.name);
    EXPECT_EQ(back.views[i].camera.width, kW);
    EXPECT_EQ(back.views[i].camera.K, d.views[i].camera.K);  // JSON keeps doubles exactly
    EXPECT_EQ(back.views[i].camera.world_to_camera, d.views[i].camera.world_to_camera);
    EXPECT_EQ(back.views[i].image, d.views[i].image);
    EXPECT_EQ(back.views[i].mask, d.views[i].mask);
    EXPECT_EQ(back.views[i].split, d.views[i].split);
  }
  EXPECT_EQ(back.split_indices("train"), (std::vector<int>{0, 1}));
  EXPECT_EQ(back.split_indices("test"), (std::vector<int>{2}));
  EXPECT_EQ(back.body.model, "builtin");
  EXPECT_EQ(back.body.params, "body.npz");

  at::Tensor alpha;
  const at::Tensor on_white = back.load_image(0, &alpha);  // straight alpha, composited on white
  const at::Tensor rgba = random_rgb(0, 4);
  const at::Tensor a = rgba.slice(2, 3, 4);
  EXPECT_EQ(on_white.sizes(), (at::IntArrayRef{kH, kW, 3}));
  EXPECT_TRUE(at::allclose(on_white, rgba.slice(2, 0, 3) * a + (1 - a), 0, 1e-6));
  EXPECT_TRUE(at::equal(alpha, rgba.select(2, 3)));
  EXPECT_TRUE(at::equal(back.load_image(1, &alpha), random_rgb(1)));
  EXPECT_FALSE(alpha.defined());  // an RGB image has no coverage
  EXPECT_TRUE(at::equal(back.load_mask(1), random_mask(11, kNumLabels)));
  EXPECT_DAMA_ERROR(back.load_mask(2), "has no mask");
}

TEST(Dataset, SmplxBodySpecRoundTrips) {
  test::TempDir dir;
  io::Dataset d = make_dataset(dir.path());
  d.body.model = "smplx";
  d.body.model_path = "/models/SMPLX_NEUTRAL.npz";
  io::write_scene_json(d);
  const io::Dataset back = io::read_dataset(dir.path());
  EXPECT_EQ(back.body.model, "smplx");
  EXPECT_EQ(back.body.model_path, "/models/SMPLX_NEUTRAL.npz");
}

TEST(DatasetInvalid, MissingOrUnreadableSceneJson) {
  test::TempDir dir;
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json");
  test::write_bytes(dir / "scene.json", "{\"version\": 1, \"labels\": [");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json");
  test::write_bytes(dir / "scene.json", "[1, 2]");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json");
}

TEST(DatasetInvalid, WrongVersion) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  j["version"] = 2;
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json: version");
}

TEST(DatasetInvalid, MissingImageNamesFileAndCamera) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  fs::remove(dir / d.views[1].image);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[1].image);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[1].camera.name);
}

TEST(DatasetInvalid, UnreadableImageNamesFile) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  test::write_bytes(dir / d.views[2].image, "definitely not a PNG");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[2].image);
}

TEST(DatasetInvalid, ImageSizeDiffersFromCamera) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  io::write_png(dir / d.views[1].image, at::zeros({kH, kW + 1, 3}));
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[1].image);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "17x12");
}

TEST(DatasetInvalid, MissingUnreadableOrMisSizedMask) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  const fs::path mask = dir / d.views[0].mask;
  fs::remove(mask);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[0].mask);
  io::write_png(mask, random_rgb(3));  // RGB, not label ids
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[0].mask);
  io::write_label_png(mask, at::zeros({kH - 1, kW}, at::kByte));
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[0].mask);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "16x11");
}

TEST(DatasetInvalid, TrainingViewWithoutMask) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  j["cameras"][1].erase("mask");
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[1].mask");
}

TEST(DatasetInvalid, MaskValueOutsideLabelSet) {
  test::TempDir dir;
  const io::Dataset d = make_dataset(dir.path());
  Json j = scene(dir.path());
  j["labels"] = {"background", "skin", "hair"};
  set_scene(dir.path(), j);
  at::Tensor mask = at::ones({kH, kW}, at::kByte);
  mask[5][7] = 4;  // "upper", not in this dataset's label list
  io::write_label_png(dir / d.views[0].mask, mask);
  io::write_label_png(dir / d.views[1].mask, at::zeros({kH, kW}, at::kByte));
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), d.views[0].mask);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "(x 7, y 5) has label id 4");
}

TEST(DatasetInvalid, NonFiniteCameraMatrix) {
  test::TempDir dir;
  make_dataset(dir.path());
  // JSON has no literal for infinity; an overflowing number is a JSON error naming the file.
  Json j = scene(dir.path());
  j["cameras"][1]["world_to_camera"][0][3] = 12345.5;
  std::string text = j.dump(2);
  text.replace(text.find("12345.5"), 7, "1e999");
  test::write_bytes(dir / "scene.json", text);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json");
  // A non-finite value that reaches the camera check (e.g. from a converter) names the field.
  Json cam = j["cameras"][1];
  cam["world_to_camera"][0][3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_DAMA_ERROR(io::camera_from_json(cam, "scene.json: cameras[1]"), "cameras[1]");
  EXPECT_DAMA_ERROR(io::camera_from_json(cam, "scene.json: cameras[1]"), "non-finite");
  cam = j["cameras"][1];
  cam["K"][0][0] = std::numeric_limits<double>::infinity();
  EXPECT_DAMA_ERROR(io::camera_from_json(cam, "scene.json: cameras[1]"), "non-finite");
}

TEST(DatasetInvalid, NonRigidOrMalformedCameraMatrices) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      j["cameras"][0]["world_to_camera"][r][c] =
          j["cameras"][0]["world_to_camera"][r][c].get<double>() * 2;
    }
  }
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[0]");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "rigid");

  j = scene(dir.path());
  j["cameras"][0]["world_to_camera"] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
  j["cameras"][2]["K"] = {{100, 0, 8}, {0, 100, 6}};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[0].world_to_camera");
  j["cameras"][0]["world_to_camera"] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[2].K");
  j["cameras"][2]["K"] = {{100, 0, 8}, {0, "f", 6}, {0, 0, 1}};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[2].K");
}

TEST(DatasetInvalid, DuplicateCameraNames) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  j["cameras"][2]["name"] = j["cameras"][0]["name"];
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[2].name");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "duplicate");
}

TEST(DatasetInvalid, EmptyTrainSplitAndBadSplitName) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  for (auto& cam : j["cameras"]) cam["split"] = "test";
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "scene.json: cameras");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "'train'");
  j["cameras"][0]["split"] = "training";
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[0].split");
}

TEST(DatasetInvalid, MissingOrCorruptBodyParams) {
  test::TempDir dir;
  make_dataset(dir.path());
  fs::remove(dir / "body.npz");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "body.npz");
  test::write_bytes(dir / "body.npz", "garbage garbage garbage garbage");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "body.npz");
  Json j = scene(dir.path());
  j["body"]["params"] = "fit/params.npz";
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "fit/params.npz");
  j["body"] = {{"model", "smplx"}, {"params", "body.npz"}};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "body.model_path");
  j["body"] = {{"model", "smpl"}};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "body.model");
}

TEST(DatasetInvalid, UnknownOrMisplacedLabelNames) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  j["labels"][2] = "hat";
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "labels[2]");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "unknown label 'hat'");
  j["labels"] = {"background", "upper", "lower"};
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "labels[1]");
  j["labels"] = Json::array();
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "labels");
}

TEST(DatasetInvalid, MissingFieldsNamed) {
  test::TempDir dir;
  make_dataset(dir.path());
  Json j = scene(dir.path());
  j["cameras"][1].erase("image");
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras[1]");
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "'image'");
  j.erase("cameras");
  set_scene(dir.path(), j);
  EXPECT_DAMA_ERROR(io::read_dataset(dir.path()), "cameras");
}

#pragma once
// The dataset directory (DESIGN.md §4, docs/data_format.md): scene.json with labels, cameras
// (with their image, mask and split) and the body reference; images/, masks/, body.npz.
//
// read_dataset validates everything up front and throws a dama::Error for the first problem,
// naming the offending file or scene.json field. Images are checked from their headers only
// (size, readability); masks are decoded (their values are checked against the label set).
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>
#include <vector>

#include "dama/core/json.h"
#include "dama/geometry/camera.h"

namespace dama::io {

struct BodySpec {
  std::string model = "builtin";    // "builtin" or "smplx"
  std::string model_path;           // SMPL-X model file (as written; not resolved here)
  std::string params = "body.npz";  // relative to the dataset root
};

struct DatasetView {
  geometry::Camera camera;  // camera.name is the view's name
  std::string image;        // path relative to the dataset root, e.g. "images/view_000.png"
  std::string mask;         // relative path; empty when the view has no mask (test views only)
  std::string split;        // "train" or "test"
};

struct Dataset {
  std::filesystem::path root;
  int version = 1;
  std::vector<std::string> labels;  // names by id, a prefix of core/labels.h's list
  std::vector<DatasetView> views;
  BodySpec body;

  // Indices into `views` whose split is `split`, in file order.
  std::vector<int> split_indices(const std::string& split) const;
  // (H,W,3) float32 in [0,1] on white: an alpha channel (straight, as PNG defines it) is
  // composited over white; grey is replicated to three channels. With `alpha`, also returns the
  // coverage, (H,W) float32 in [0,1], or an undefined tensor when the image has no alpha channel.
  at::Tensor load_image(int view, at::Tensor* alpha = nullptr) const;
  // (H,W) uint8 label ids. Throws dama::Error when the view has no mask.
  at::Tensor load_mask(int view) const;
  std::filesystem::path image_path(int view) const;
  std::filesystem::path mask_path(int view) const;
  std::filesystem::path body_params_path() const;
};

constexpr int kDatasetVersion = 1;

Dataset read_dataset(const std::filesystem::path& dir);
// Writes dir/scene.json (atomically) from `dataset` (root, labels, views, body); images, masks
// and body.npz are written by the caller.
void write_scene_json(const Dataset& dataset);

// A camera's scene.json object (name, width, height, K 3x3, world_to_camera 4x4), and back;
// `field` names the object in errors ("/data/scene.json: cameras[2]").
Json camera_to_json(const geometry::Camera& camera);
geometry::Camera camera_from_json(const Json& j, const std::string& field);

}  // namespace dama::io

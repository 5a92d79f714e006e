#include "dama/io/dataset.h"

#include <ATen/ATen.h>

#include <cmath>
#include <set>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/paths.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

constexpr const char* kSceneFile = "scene.json";

// A row-major matrix from nested ([[..],[..]]) or flat JSON arrays of numbers.
template <std::size_t N>
std::array<double, N> read_matrix(const Json& j, const std::string& key, int rows, int cols,
                                  const std::string& field) {
  const std::string where = field + "." + key;
  if (!j.contains(key)) throw Error(field, "missing field '" + key + "'");
  const Json& m = j.at(key);
  const std::string shape = std::to_string(rows) + "x" + std::to_string(cols);
  std::vector<const Json*> values;
  if (m.is_array() && m.size() == static_cast<std::size_t>(rows) && m[0].is_array()) {
    for (const Json& row : m) {
      if (!row.is_array() || row.size() != static_cast<std::size_t>(cols)) {
        throw Error(where, "must be a " + shape + " array of numbers");
      }
      for (const Json& v : row) values.push_back(&v);
    }
  } else if (m.is_array() && m.size() == N) {
    for (const Json& v : m) values.push_back(&v);
  } else {
    throw Error(where, "must be a " + shape + " array of numbers");
  }
  std::array<double, N> out{};
  for (std::size_t i = 0; i < N; ++i) {
    if (!values[i]->is_number()) {
      throw Error(where, "entry [" + std::to_string(i / cols) + "][" + std::to_string(i % cols) +
                             "] is not a number: " + values[i]->dump());
    }
    out[i] = values[i]->get<double>();
  }
  return out;
}

Json matrix_json(const double* m, int rows, int cols) {
  Json out = Json::array();
  for (int r = 0; r < rows; ++r) {
    Json row = Json::array();
    for (int c = 0; c < cols; ++c) row.push_back(m[r * cols + c]);
    out.push_back(row);
  }
  return out;
}

std::vector<std::string> read_labels(const Json& scene, const std::string& source) {
  const auto labels = json_get<std::vector<std::string>>(scene, "labels", source);
  require(!labels.empty(), source + ": labels", "must list at least 'background'");
  require(labels.size() <= static_cast<std::size_t>(kNumLabels), source + ": labels",
          "lists " + std::to_string(labels.size()) + " labels; dama knows " +
              std::to_string(kNumLabels));
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const std::string field = source + ": labels[" + std::to_string(i) + "]";
    const int id = label_from_name(labels[i], field);
    require(id == static_cast<int>(i), field,
            "label '" + labels[i] + "' has id " + std::to_string(id) + " but is listed at index " +
                std::to_string(i) +
                " (labels are listed by id: background, skin, hair, shoes, "
                "upper, lower, outer)");
  }
  return labels;
}

BodySpec read_body(const Json& scene, const std::string& source) {
  BodySpec body;
  if (!scene.contains("body")) return body;
  const std::string field = source + ": body";
  const Json& j = scene.at("body");
  require(j.is_object(), field, "must be an object");
  body.model = json_get_or<std::string>(j, "model", body.model, field);
  body.model_path = json_get_or<std::string>(j, "model_path", body.model_path, field);
  body.params = json_get_or<std::string>(j, "params", body.params, field);
  require(body.model == "builtin" || body.model == "smplx", field + ".model",
          "must be 'builtin' or 'smplx', not '" + body.model + "'");
  require(body.model != "smplx" || !body.model_path.empty(), field + ".model_path",
          "is required for the 'smplx' body model");
  require(!body.params.empty(), field + ".params", "must name the body parameter file");
  return body;
}

DatasetView read_view(const Json& j, const std::string& field) {
  require(j.is_object(), field, "must be an object");
  DatasetView view;
  view.camera = camera_from_json(j, field);
  view.image = json_get<std::string>(j, "image", field);
  view.mask = json_get_or<std::string>(j, "mask", "", field);
  view.split = json_get<std::string>(j, "split", field);
  require(view.split == "train" || view.split == "test", field + ".split",
          "must be 'train' or 'test', not '" + view.split + "'");
  require(!view.image.empty(), field + ".image", "must not be empty");
  require(view.split != "train" || !view.mask.empty(), field + ".mask",
          "training view '" + view.camera.name + "' needs a mask");
  return view;
}

std::string size_text(int w, int h) {
  return std::to_string(w) + "x" + std::to_string(h);
}

void check_image(const Dataset& d, int i, const std::string& field) {
  const DatasetView& v = d.views[i];
  const fs::path path = d.image_path(i);
  std::error_code ec;
  require(fs::exists(path, ec), path.string(),
          "image of camera '" + v.camera.name + "' (" + field + ".image) not found");
  const ImageInfo info = read_image_info(path);
  require(info.width == v.camera.width && info.height == v.camera.height, path.string(),
          "image is " + size_text(info.width, info.height) + ", but camera '" + v.camera.name +
              "' (" + field + ") is " + size_text(v.camera.width, v.camera.height));
}

void check_mask(const Dataset& d, int i, const std::string& field) {
  const DatasetView& v = d.views[i];
  if (v.mask.empty()) return;
  const fs::path path = d.mask_path(i);
  std::error_code ec;
  require(fs::exists(path, ec), path.string(),
          "mask of camera '" + v.camera.name + "' (" + field + ".mask) not found");
  const at::Tensor mask = read_label_png(path);
  require(mask.size(1) == v.camera.width && mask.size(0) == v.camera.height, path.string(),
          "mask is " + size_text(mask.size(1), mask.size(0)) + ", but camera '" + v.camera.name +
              "' (" + field + ") is " + size_text(v.camera.width, v.camera.height));
  const auto limit = static_cast<std::uint8_t>(d.labels.size());
  const std::uint8_t* p = mask.data_ptr<std::uint8_t>();
  const std::int64_t n = mask.numel();
  for (std::int64_t k = 0; k < n; ++k) {
    if (p[k] >= limit) {
      throw Error(path.string(), "pixel (x " + std::to_string(k % v.camera.width) + ", y " +
                                     std::to_string(k / v.camera.width) + ") has label id " +
                                     std::to_string(p[k]) + ", outside the dataset's labels 0.." +
                                     std::to_string(limit - 1));
    }
  }
}

void check_body_params(const Dataset& d) {
  const fs::path path = d.body_params_path();
  std::error_code ec;
  require(fs::exists(path, ec), path.string(),
          "body parameter file (scene.json body.params) not found");
  inspect_npz(path);  // throws naming the file when it is not a readable npz
}

}  // namespace

Json camera_to_json(const geometry::Camera& camera) {
  return Json{{"name", camera.name},
              {"width", camera.width},
              {"height", camera.height},
              {"K", matrix_json(camera.K.data(), 3, 3)},
              {"world_to_camera", matrix_json(camera.world_to_camera.data(), 4, 4)}};
}

geometry::Camera camera_from_json(const Json& j, const std::string& field) {
  geometry::Camera cam;
  cam.name = json_get<std::string>(j, "name", field);
  require(!cam.name.empty(), field + ".name", "must not be empty");
  for (const char* key : {"width", "height"}) {
    if (j.contains(key) && j.at(key).is_number_float()) {
      throw Error(field + "." + key,
                  "must be an integer number of pixels, not " + j.at(key).dump());
    }
  }
  cam.width = json_get<int>(j, "width", field);
  cam.height = json_get<int>(j, "height", field);
  cam.K = read_matrix<9>(j, "K", 3, 3, field);
  cam.world_to_camera = read_matrix<16>(j, "world_to_camera", 4, 4, field);
  geometry::validate_camera(cam, field + " ('" + cam.name + "')");
  return cam;
}

std::vector<int> Dataset::split_indices(const std::string& split) const {
  std::vector<int> out;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    if (views[i].split == split) out.push_back(i);
  }
  return out;
}

fs::path Dataset::image_path(int view) const {
  return root / views.at(view).image;
}
fs::path Dataset::mask_path(int view) const {
  return root / views.at(view).mask;
}
fs::path Dataset::body_params_path() const {
  return root / body.params;
}

at::Tensor Dataset::load_image(int view, at::Tensor* alpha) const {
  const fs::path path = image_path(view);
  const geometry::Camera& cam = views.at(view).camera;
  at::Tensor img = read_image(path);
  require(img.size(0) == cam.height && img.size(1) == cam.width, path.string(),
          "image is " + size_text(img.size(1), img.size(0)) + ", but camera '" + cam.name +
              "' is " + size_text(cam.width, cam.height));
  const std::int64_t c = img.size(2);
  const bool has_alpha = c == 2 || c == 4;
  if (alpha) *alpha = has_alpha ? img.select(2, c - 1).contiguous() : at::Tensor();
  const auto rgb = c >= 3 ? img.slice(2, 0, 3) : img.slice(2, 0, 1).expand({-1, -1, 3});
  if (!has_alpha) return rgb.contiguous();
  const auto a = img.slice(2, c - 1, c);
  return (rgb * a + (1 - a)).contiguous();
}

at::Tensor Dataset::load_mask(int view) const {
  const DatasetView& v = views.at(view);
  require(!v.mask.empty(), (root / kSceneFile).string(),
          "camera '" + v.camera.name + "' has no mask");
  const fs::path path = mask_path(view);
  at::Tensor mask = read_label_png(path);
  require(mask.size(0) == v.camera.height && mask.size(1) == v.camera.width, path.string(),
          "mask is " + size_text(mask.size(1), mask.size(0)) + ", but camera '" + v.camera.name +
              "' is " + size_text(v.camera.width, v.camera.height));
  return mask;
}

Dataset read_dataset(const fs::path& dir) {
  Dataset d;
  d.root = dir;
  const std::string source = (dir / kSceneFile).string();
  const Json scene = read_json(dir / kSceneFile);
  require(scene.is_object(), source, "must hold a JSON object");
  d.version = json_get<int>(scene, "version", source);
  require(d.version == kDatasetVersion, source + ": version",
          "unsupported dataset version " + std::to_string(d.version) +
              " (this dama reads version " + std::to_string(kDatasetVersion) + ")");
  d.labels = read_labels(scene, source);

  require(scene.contains("cameras") && scene.at("cameras").is_array(), source,
          "missing field 'cameras' (an array)");
  const Json& cameras = scene.at("cameras");
  require(!cameras.empty(), source + ": cameras", "is empty");
  std::set<std::string> names;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const std::string field = source + ": cameras[" + std::to_string(i) + "]";
    DatasetView view = read_view(cameras[i], field);
    require(names.insert(view.camera.name).second, field + ".name",
            "duplicate camera name '" + view.camera.name + "'");
    d.views.push_back(std::move(view));
  }
  require(!d.split_indices("train").empty(), source + ": cameras",
          "no camera has split 'train' (the training split is empty)");
  d.body = read_body(scene, source);

  for (int i = 0; i < static_cast<int>(d.views.size()); ++i) {
    const std::string field = "cameras[" + std::to_string(i) + "]";
    path_inside(d.root, d.views[i].image, source + ": " + field + ".image");
    if (!d.views[i].mask.empty()) {
      path_inside(d.root, d.views[i].mask, source + ": " + field + ".mask");
    }
    check_image(d, i, field);
    check_mask(d, i, field);
  }
  path_inside(d.root, d.body.params, source + ": body.params");
  check_body_params(d);
  return d;
}

void write_scene_json(const Dataset& d) {
  const std::string source = (d.root / kSceneFile).string();
  Json cameras = Json::array();
  for (const DatasetView& v : d.views) {
    Json c = camera_to_json(v.camera);
    c["image"] = v.image;
    if (!v.mask.empty()) c["mask"] = v.mask;
    c["split"] = v.split;
    cameras.push_back(c);
  }
  Json body = {{"model", d.body.model}, {"params", d.body.params}};
  if (!d.body.model_path.empty()) body["model_path"] = d.body.model_path;
  const Json scene = {
      {"version", d.version}, {"labels", d.labels}, {"cameras", cameras}, {"body", body}};
  write_json(d.root / kSceneFile, scene);
}

}  // namespace dama::io

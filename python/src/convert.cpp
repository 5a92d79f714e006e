#include "convert.h"

#include <ATen/ATen.h>

#include <algorithm>

#include "dama/core/error.h"

namespace dama::python {

at::Tensor to_tensor(py::handle value, at::ScalarType dtype) {
  py::module_ torch = py::module_::import("torch");
  const py::object dtypes = torch.attr(dtype == at::kDouble ? "float64" : "float32");
  py::object tensor = torch.attr("as_tensor")(value, py::arg("dtype") = dtypes);
  return tensor.cast<at::Tensor>();
}

py::object to_python(const Json& json) {
  return py::module_::import("json").attr("loads")(json.dump());
}

Json to_json(py::handle value) {
  const std::string text = py::module_::import("json").attr("dumps")(value).cast<std::string>();
  return Json::parse(text);
}

py::dict to_dict(const body::BodyParams& params) {
  py::dict d;
  body::BodyParams copy = params;
  for (const std::string& name : body::param_names())
    d[py::str(name)] = *body::param_tensor(copy, name);
  d["gender"] = params.gender;
  return d;
}

body::BodyParams from_dict(const py::dict& values, body::BodyParams base,
                           const std::string& source) {
  for (const auto& [key, value] : values) {
    const std::string name = py::str(key);
    if (name == "gender") {
      base.gender = py::str(value);
      continue;
    }
    at::Tensor* tensor = body::param_tensor(base, name);
    require(tensor != nullptr, source,
            "unknown body parameter '" + name + "' (" + body::param_list() + ", gender)");
    *tensor = to_tensor(value, at::kFloat).reshape({-1});
  }
  base.validate(source);
  return base;
}

namespace {

template <std::size_t N>
std::array<double, N> to_array(py::handle value, int64_t rows, int64_t cols,
                               const std::string& source) {
  const at::Tensor t = to_tensor(value, at::kDouble).detach().contiguous();
  require(t.dim() == 2 && t.size(0) == rows && t.size(1) == cols, source,
          "expected a (" + std::to_string(rows) + "," + std::to_string(cols) + ") matrix");
  std::array<double, N> out{};
  std::copy(t.data_ptr<double>(), t.data_ptr<double>() + N, out.begin());
  return out;
}

}  // namespace

geometry::Camera make_camera(py::handle K, py::handle world_to_camera, int width, int height,
                             const std::string& name) {
  geometry::Camera cam;
  cam.name = name;
  cam.width = width;
  cam.height = height;
  cam.K = to_array<9>(K, 3, 3, "Camera.K");
  cam.world_to_camera = to_array<16>(world_to_camera, 4, 4, "Camera.world_to_camera");
  geometry::validate_camera(cam, "Camera");
  return cam;
}

}  // namespace dama::python

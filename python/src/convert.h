#pragma once
// Conversions between Python objects and the C++ library's types, shared by the binding files.
#include <torch/extension.h>

#include <string>

#include "dama/body/body_params.h"
#include "dama/core/json.h"
#include "dama/geometry/camera.h"

namespace dama::python {

namespace py = pybind11;

// A torch.Tensor, or anything torch.as_tensor takes (nested lists, numbers, numpy arrays), as an
// at::Tensor of `dtype`. A tensor of another dtype is cast differentiably; one of that dtype is
// shared (no copy).
at::Tensor to_tensor(py::handle value, at::ScalarType dtype);

// nlohmann JSON ⇄ Python (dicts, lists, numbers, strings, None) through the json module.
py::object to_python(const Json& json);
Json to_json(py::handle value);

// Body parameters as a dict of tensors with SMPL-X names (plus "gender"); from_dict starts from
// `base` and replaces the keys given. Unknown keys and bad sizes are dama::Errors naming `source`.
py::dict to_dict(const body::BodyParams& params);
body::BodyParams from_dict(const py::dict& values, body::BodyParams base,
                           const std::string& source);

// K (3,3) and world_to_camera (4,4) as tensors or nested lists.
geometry::Camera make_camera(py::handle K, py::handle world_to_camera, int width, int height,
                             const std::string& name);

}  // namespace dama::python

#pragma once
// The pieces of the _dama extension module, one function per binding file.
#include <torch/extension.h>

#include <optional>

#include "dama/core/progress.h"

namespace dama::python {

namespace py = pybind11;

void bind_core(py::module_& m);    // Camera, rasterize, Dataset, Body, synth, images
void bind_avatar(py::module_& m);  // reconstruct, evaluate, Avatar

// While alive, every progress update of the C++ library (called with the GIL released) takes
// the GIL, lets Python handle a pending signal (Ctrl-C raises KeyboardInterrupt there) and calls
// `callback(stage, done, total, values)` when one is given. Whatever Python raises propagates
// out of the C++ loop as py::error_already_set, leaving its checkpoints on disk.
class PythonProgress {
 public:
  explicit PythonProgress(std::optional<py::function> callback = std::nullopt);
  ~PythonProgress();
  PythonProgress(const PythonProgress&) = delete;
  PythonProgress& operator=(const PythonProgress&) = delete;
};

}  // namespace dama::python

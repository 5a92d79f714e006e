// The _dama extension module (imported by the dama package's __init__.py after torch).
#include "bindings.h"

#include "dama/core/allocator.h"
#include "dama/core/error.h"

namespace dama::python {

PythonProgress::PythonProgress(std::optional<py::function> callback) {
  set_progress_observer([callback](const std::string& stage, long done, long total,
                                   const ProgressBar::Values& values) {
    py::gil_scoped_acquire acquire;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    if (!callback) return;
    py::dict named;
    for (const auto& [name, value] : values) named[py::str(name)] = value;
    (*callback)(stage, done, total, named);
  });
}

PythonProgress::~PythonProgress() {
  set_progress_observer({});
}

}  // namespace dama::python

PYBIND11_MODULE(_dama, m) {
  namespace py = pybind11;
  m.doc() = "dama: layered, body-anchored 2D Gaussian avatars (the C++ library's bindings)";
  static py::exception<dama::Error> error(m, "Error", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const dama::Error& e) {
      PyErr_SetString(error.ptr(), e.what());
    }
  });
  // For tests: where the C++ side sees a tensor's data (equal to tensor.data_ptr(): no copy).
  m.def("_data_ptr",
        [](const at::Tensor& t) { return reinterpret_cast<std::uintptr_t>(t.data_ptr()); });
  m.def("retain_freed_memory", &dama::retain_freed_memory,
        "Keep freed heap memory in the process (as the dama command does): long reconstructions "
        "run about a third faster; resident memory stays at its peak. Process-wide, not undone.");
  dama::python::bind_core(m);
  dama::python::bind_avatar(m);
}

# The `dama` Python package: build/python/dama/ holds __init__.py and the extension _dama, a thin
# pybind11 layer over the C++ library. Needs pybind11 and Debian's python3-torch, whose libtorch
# is the one the library is built against (at::Tensor then crosses as torch.Tensor, no copy).
if(DAMA_PYTHON STREQUAL "OFF")
  return()
endif()

# The system interpreter, whose torch is Debian's python3-torch (another python3 may come first
# on PATH). FindPython's `Python`, not `Python3`: pybind11 takes `Python` when both are found, and
# a CUDA libtorch's CMake package finds `Python` (its interpreter alone).
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3 COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG QUIET)
find_library(DAMA_TORCH_PYTHON_LIBRARY torch_python HINTS ${TORCH_INSTALL_PREFIX}/lib)
set(missing "")
if(NOT Python_FOUND)
  list(APPEND missing "Python 3 headers (python3-dev)")
endif()
if(NOT pybind11_FOUND)
  list(APPEND missing "pybind11 (pybind11-dev)")
endif()
if(NOT DAMA_TORCH_PYTHON_LIBRARY)
  list(APPEND missing "libtorch_python (python3-torch)")
endif()
if(Python_FOUND)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import torch; print(torch.__version__)"
                  OUTPUT_VARIABLE python_torch_version OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE python_torch_missing ERROR_QUIET)
  if(python_torch_missing)
    list(APPEND missing "torch for ${Python_EXECUTABLE} (python3-torch)")
  endif()
endif()
if(missing)
  list(JOIN missing ", " missing_text)
  if(DAMA_PYTHON STREQUAL "ON")
    message(FATAL_ERROR "DAMA_PYTHON=ON but these are missing: ${missing_text}")
  endif()
  message(STATUS "dama: the Python module is not built; missing: ${missing_text}")
  return()
endif()
message(STATUS "dama: Python module for ${Python_EXECUTABLE} (torch ${python_torch_version})")

file(GLOB binding_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no link-time optimisation of the whole library into the module (minutes of linking).
pybind11_add_module(_dama MODULE NO_EXTRAS ${binding_sources})
target_link_libraries(_dama PRIVATE dama_core ${DAMA_TORCH_PYTHON_LIBRARY})
set(package_dir ${CMAKE_BINARY_DIR}/python/dama)
set_target_properties(_dama PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${package_dir})
add_custom_command(TARGET _dama POST_BUILD
                   COMMAND ${CMAKE_COMMAND} -E copy_if_different
                           ${CMAKE_CURRENT_SOURCE_DIR}/dama/__init__.py ${package_dir}/__init__.py)
set(DAMA_PYTHON_PACKAGE_PARENT ${CMAKE_BINARY_DIR}/python PARENT_SCOPE)
set(DAMA_PYTHON_EXECUTABLE ${Python_EXECUTABLE} PARENT_SCOPE)

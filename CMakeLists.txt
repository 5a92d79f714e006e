cmake_minimum_required(VERSION 3.25)
project(dama VERSION 0.1.0 LANGUAGES CXX)

option(DAMA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DAMA_BUILD_BENCH "Build the Google Benchmark benches" ON)
set(DAMA_CUDA "AUTO" CACHE STRING "Build the CUDA rasterizer kernels: AUTO (when nvcc is found), ON or OFF")
option(DAMA_KERNELS_ONLY
       "Build only the rasterizer kernels and their CUDA check and benchmark (no libtorch; scripts/device_check.sh)"
       OFF)
set(DAMA_PYTHON "AUTO" CACHE STRING
    "Build the Python module (pybind11-dev and python3-torch): AUTO, ON or OFF")
option(DAMA_FUZZ "Build the libFuzzer targets of fuzz/ (clang; scripts/fuzz.sh)" OFF)
option(DAMA_SANITIZE "The ASan + UBSan build of scripts/sanitize.sh (flags given there)" OFF)

# The CUDA kernels' architectures (cmake/dama_cuda.cmake): sm_90 SASS plus compute_90 PTX unless
# -DCMAKE_CUDA_ARCHITECTURES or CUDAARCHS says otherwise; cached before a CUDA libtorch's CMake
# package enables CUDA with the compiler's default.
if(DEFINED ENV{CUDAARCHS})
  set(CMAKE_CUDA_ARCHITECTURES "$ENV{CUDAARCHS}" CACHE STRING "CUDA architectures of dama's kernels")
else()
  set(CMAKE_CUDA_ARCHITECTURES 90 CACHE STRING "CUDA architectures of dama's kernels")
endif()
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# ccache, configured so that the precompiled header is cacheable (pch_defines, time_macros) and
# so that a clone in another folder hits the cache too (paths under the source tree hashed
# relative to it).
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER
      ${CMAKE_COMMAND} -E env
      CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime
      CCACHE_BASEDIR=${PROJECT_SOURCE_DIR} CCACHE_NOHASHDIR=1 ${CCACHE_PROGRAM})
endif()

if(DAMA_KERNELS_ONLY)
  include(cmake/dama_cuda.cmake)
  if(NOT DAMA_HAVE_CUDA)
    message(FATAL_ERROR "DAMA_KERNELS_ONLY=ON needs a CUDA compiler")
  endif()
  enable_testing()
  add_test(NAME cuda.kernels COMMAND test_cuda_kernels)
  set_tests_properties(cuda.kernels PROPERTIES SKIP_RETURN_CODE 77)
  return()
endif()

find_package(Torch REQUIRED)
# A CUDA libtorch's CMake package enables CUDA itself and sets, for every CUDA target, its own
# architectures (CMAKE_CUDA_ARCHITECTURES OFF, -gencode flags from TORCH_CUDA_ARCH_LIST or a
# default list) and flags, in variables that hide the cache's. dama's kernels include no
# libtorch: they keep the architectures and flags of dama's own build.
unset(CMAKE_CUDA_ARCHITECTURES)
unset(CMAKE_CUDA_FLAGS)
# A libtorch that needs a newer C++ than 17 (PyTorch's from 2.13 on need C++20) says so on its
# target, but that property does not pass to the targets that link it.
get_target_property(DAMA_TORCH_CXX_STANDARD torch CXX_STANDARD)
if(DAMA_TORCH_CXX_STANDARD AND DAMA_TORCH_CXX_STANDARD GREATER CMAKE_CXX_STANDARD)
  message(STATUS "dama: C++${DAMA_TORCH_CXX_STANDARD}, as this libtorch requires")
  set(CMAKE_CXX_STANDARD ${DAMA_TORCH_CXX_STANDARD})
endif()
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(ZLIB REQUIRED)
find_package(JPEG REQUIRED)
find_package(assimp REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_path(STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb REQUIRED)
find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp REQUIRED)

include(cmake/dama_cuda.cmake)
if(DAMA_HAVE_CUDA)
  message(STATUS "dama: CUDA rasterizer kernels built (${CMAKE_CUDA_ARCHITECTURES}); render::rasterize "
                 "runs them for CUDA tensors (which need a CUDA libtorch: docs/rasterizer.md)")
endif()

include_directories(SYSTEM ${STB_INCLUDE_DIR} ${NANOFLANN_INCLUDE_DIR})
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-Wall> $<$<COMPILE_LANGUAGE:CXX>:-Wextra>
                    $<$<COMPILE_LANGUAGE:CXX>:-Wno-unused-parameter>
                    $<$<COMPILE_LANGUAGE:CXX>:-Wno-sign-compare>)
# Every object is position independent, so that the module libraries also link into the Python
# extension; one flag for every target keeps the shared precompiled header valid for all.
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-fPIC>)
if(DAMA_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DAMA_FUZZ=ON needs clang (libFuzzer): CXX=clang++-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g1
                      -Wno-unknown-pragmas)
  add_link_options(-fsanitize=address,undefined)
else()
  # at::parallel_for is a header template whose `#pragma omp parallel` is compiled into dama's own
  # objects: without OpenMP there (libtorch's own libgomp), every dama kernel runs on one thread.
  # (Not in the fuzzing build: clang's OpenMP runtime is not libtorch's, and readers run serially.)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
  link_libraries(OpenMP::OpenMP_CXX)
endif()
include(cmake/dama_module.cmake)

# One precompiled libtorch header, reused by every module that includes libtorch.
add_library(dama_pch STATIC cmake/pch.cpp)
target_link_libraries(dama_pch PUBLIC torch)
target_precompile_headers(dama_pch PRIVATE <torch/torch.h>)

# One static library per module folder under src/dama/; `dama_core` bundles them all.
dama_module(core      DEPS nlohmann_json::nlohmann_json)
dama_module(geometry  DEPS dama_core_base torch)
dama_module(io        DEPS dama_geometry PkgConfig::LIBZIP ZLIB::ZLIB JPEG::JPEG assimp::assimp)
dama_module(body      DEPS dama_io dama_geometry)
dama_module(render    DEPS dama_geometry)
# A generated header, not a -D flag, says whether the CUDA kernels are linked: every module then
# keeps compiling with the one shared precompiled header.
set(DAMA_WITH_CUDA_KERNELS ${DAMA_HAVE_CUDA})
configure_file(cmake/render_backends.h.in ${CMAKE_BINARY_DIR}/generated/dama/render/backends.h)
target_include_directories(dama_render PUBLIC ${CMAKE_BINARY_DIR}/generated)
if(DAMA_HAVE_CUDA)
  target_link_libraries(dama_render PUBLIC dama_raster_cuda)
endif()
dama_module(losses    DEPS dama_render)
dama_module(model     DEPS dama_body dama_render)
if(DAMA_HAVE_CUDA)
  target_link_libraries(dama_model PUBLIC dama_anchor_cuda)
endif()
dama_module(synth     DEPS dama_body dama_render dama_io)
dama_module(importer  DEPS dama_synth)
dama_module(avatar    DEPS dama_model dama_losses dama_io)
dama_module(eval      DEPS dama_avatar)
dama_module(recon     DEPS dama_avatar dama_eval)
dama_module(animate   DEPS dama_eval)
dama_module(compose   DEPS dama_recon)
dama_module(server    DEPS dama_compose dama_animate PkgConfig::HTTPLIB)
dama_bundle_core()
if(DAMA_SANITIZE)
  # stb_image_write's JPEG encoder left-shifts negative values (undefined before C++20, what every
  # compiler does anyway); the rest of image.cpp keeps every check.
  set_source_files_properties(src/dama/io/image.cpp PROPERTIES COMPILE_OPTIONS
                              -fno-sanitize=shift-base)
endif()

add_subdirectory(apps/dama)
add_subdirectory(python)
if(DAMA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DAMA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(DAMA_FUZZ)
  add_subdirectory(fuzz)
endif()

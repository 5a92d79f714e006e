# The CUDA kernels (the rasterizer's, src/dama/render/cuda/, docs/rasterizer.md; the anchor map's,
# src/dama/model/cuda/): built whenever nvcc is found (DAMA_CUDA=AUTO) or required (ON), for
# CMAKE_CUDA_ARCHITECTURES (90 unless given: CMakeLists.txt). Compiling needs no GPU; the kernel
# check (test_cuda_kernels) and the benchmark (bench_cuda_rasterizer) need no libtorch either: they
# compare against the CPU kernels built as a standalone library. Sets DAMA_HAVE_CUDA.
set(DAMA_HAVE_CUDA OFF)
if(DAMA_FUZZ OR DAMA_SANITIZE)
  # Their instrumentation flags are the host compiler's, not nvcc's.
  message(STATUS "dama: the CUDA kernels are not built in the fuzzing or sanitizer build")
elseif(NOT DAMA_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    set(DAMA_HAVE_CUDA ON)
    # The executables are linked by the C++ compiler with its own C++ runtime. A CUDA host compiler
    # older than it (nvcc refuses newer ones: Debian 13's CUDA 12.4 compiles with GCC 13 beside
    # the system's GCC 14) would otherwise put its own, older libstdc++ first on the link line.
    foreach(dir IN LISTS CMAKE_CUDA_IMPLICIT_LINK_DIRECTORIES)
      if(EXISTS "${dir}/libstdc++.so" AND NOT dir IN_LIST CMAKE_CXX_IMPLICIT_LINK_DIRECTORIES)
        list(REMOVE_ITEM CMAKE_CUDA_IMPLICIT_LINK_DIRECTORIES "${dir}")
        message(STATUS "dama: links without the CUDA host compiler's C++ runtime in ${dir}")
      endif()
    endforeach()
  elseif(DAMA_CUDA STREQUAL "ON")
    message(FATAL_ERROR "DAMA_CUDA=ON but no CUDA compiler (nvcc) was found")
  else()
    message(STATUS "dama: no CUDA compiler found; the CUDA kernels are not built")
  endif()
endif()

# The CPU kernels on std::thread instead of libtorch's pool: the reference of the kernel checks
# (test_cuda_kernels on a GPU, and on the host emulation of tests/cuda/emulation/).
find_package(Threads REQUIRED)
add_library(dama_raster_cpu_standalone STATIC EXCLUDE_FROM_ALL
            ${PROJECT_SOURCE_DIR}/src/dama/render/cpu/raster_cpu.cpp)
target_include_directories(dama_raster_cpu_standalone PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(dama_raster_cpu_standalone PUBLIC DAMA_RASTER_STANDALONE)
target_link_libraries(dama_raster_cpu_standalone PUBLIC Threads::Threads)
# As the kernels: no contraction into FMA (the default of GCC on targets that have FMA).
target_compile_options(dama_raster_cpu_standalone PRIVATE -ffp-contract=off)

if(DAMA_HAVE_CUDA)
  add_library(dama_raster_cuda STATIC ${PROJECT_SOURCE_DIR}/src/dama/render/cuda/raster_cuda.cu)
  target_include_directories(dama_raster_cuda PUBLIC ${PROJECT_SOURCE_DIR}/src)
  # No FMA contraction: the per-pixel arithmetic then rounds as on the CPU (docs/rasterizer.md).
  target_compile_options(dama_raster_cuda PRIVATE --fmad=false)
  set_target_properties(dama_raster_cuda PROPERTIES CUDA_RUNTIME_LIBRARY Static
                                                    POSITION_INDEPENDENT_CODE ON)
  # The anchored-to-world map (src/dama/model/cuda/): one thread per Gaussian.
  add_library(dama_anchor_cuda STATIC ${PROJECT_SOURCE_DIR}/src/dama/model/cuda/anchor_cuda.cu)
  target_include_directories(dama_anchor_cuda PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(dama_anchor_cuda PRIVATE --fmad=false)
  set_target_properties(dama_anchor_cuda PROPERTIES CUDA_RUNTIME_LIBRARY Static
                                                    POSITION_INDEPENDENT_CODE ON)

  if(DAMA_BUILD_TESTS OR DAMA_KERNELS_ONLY)
    add_executable(test_cuda_kernels ${PROJECT_SOURCE_DIR}/tests/cuda/test_cuda_kernels.cpp)
    target_include_directories(test_cuda_kernels PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_link_libraries(test_cuda_kernels PRIVATE dama_raster_cuda dama_anchor_cuda
                                                    dama_raster_cpu_standalone)
    add_executable(bench_cuda_rasterizer ${PROJECT_SOURCE_DIR}/bench/cuda/bench_cuda_rasterizer.cpp)
    target_include_directories(bench_cuda_rasterizer PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_link_libraries(bench_cuda_rasterizer PRIVATE dama_raster_cuda dama_raster_cpu_standalone)
  endif()
endif()

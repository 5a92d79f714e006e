find_package(GTest REQUIRED)
include(GoogleTest)

# tests/test_<module>[_<topic>].cpp -> one executable linked against dama_<module>
# (or dama_core when no such module exists), its tests registered one by one with CTest.
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_library(dama_test_support STATIC support/test_support.cpp)
target_link_libraries(dama_test_support PUBLIC dama_core_base GTest::gtest)
target_include_directories(dama_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# No absolute paths of this checkout in any test's compile line (ccache hits from another clone):
# the dama executable is found relative to the test executables.
file(RELATIVE_PATH dama_from_tests ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_BINARY_DIR}/apps/dama/dama)
target_compile_definitions(dama_test_support PRIVATE DAMA_TEST_PYTHON="/usr/bin/python3"
                           DAMA_FROM_TESTS="${dama_from_tests}")

# ctest -j runs tests side by side, each with as many OpenMP threads as there are cores: threads
# that spin while they wait then take the cores from the other test (measured: two viewer
# fixtures side by side took 91 s with spinning, 17 s without, 12.5 s for one alone).
set(DAMA_TEST_ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")

# Tests of modules still being written: built (so they keep compiling) but not registered with
# CTest until their module is finished. Listed loudly at configure time.
set(DAMA_TESTS_IN_PROGRESS)

foreach(src ${test_sources})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX MATCH "^test_([a-z]+)" _ ${name})
  set(module ${CMAKE_MATCH_1})
  set(module_target dama_${module})
  if(module STREQUAL "core")
    set(module_target dama_core_base)
  elseif(NOT TARGET ${module_target})
    set(module_target dama_core)
  endif()
  add_executable(${name} ${src})
  if(name MATCHES "_end_to_end$")  # drives the command line
    add_dependencies(${name} dama)
  endif()
  target_link_libraries(${name} PRIVATE ${module_target} dama_test_support GTest::gtest_main)
  if(name STREQUAL "test_recon_body_refinement")  # its subject comes from dama synth
    target_link_libraries(${name} PRIVATE dama_synth dama_eval)
  endif()
  if(NOT module STREQUAL "core")
    target_precompile_headers(${name} REUSE_FROM dama_pch)
  endif()
  if(name IN_LIST DAMA_TESTS_IN_PROGRESS)
    message(WARNING "dama: ${name} is built but not run: its module is unfinished")
    continue()
  endif()
  # COST: the longest test starts first when CTest has no timings yet (a fresh clone, CI).
  set(cost 0)
  if(name STREQUAL "test_recon_end_to_end")
    set(cost 1000)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
                       PROPERTIES ENVIRONMENT "${DAMA_TEST_ENVIRONMENT}" COST ${cost})
endforeach()

# tests/python/test_*.py: pytest files for the Python package, one CTest test each, run by the
# interpreter the package is built for, with the dama executable beside it for comparisons.
if(DAMA_PYTHON_PACKAGE_PARENT)
  file(GLOB python_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/test_*.py)
  foreach(src ${python_tests})
    get_filename_component(name ${src} NAME_WE)
    add_test(NAME python.${name}
             COMMAND ${DAMA_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${src})
    # COST: started first, beside the longest C++ test, when CTest has no timings yet (CI).
    set_tests_properties(python.${name} PROPERTIES COST 200
                         ENVIRONMENT "${DAMA_TEST_ENVIRONMENT};PYTHONPATH=${DAMA_PYTHON_PACKAGE_PARENT};DAMA_EXECUTABLE=$<TARGET_FILE:dama>")
  endforeach()
endif()

# The bad-input catalogue (tests/bad_inputs/): pytest through the system interpreter (numpy and
# pytest from Debian), in two shards so that ctest -j 2 runs them side by side.
foreach(shard 0 1)
  add_test(NAME bad_inputs.shard${shard}
           COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/bad_inputs/test_bad_inputs.py)
  set_tests_properties(bad_inputs.shard${shard} PROPERTIES COST 150
                       ENVIRONMENT "${DAMA_TEST_ENVIRONMENT};DAMA_SHARD=${shard}/2;DAMA_EXECUTABLE=$<TARGET_FILE:dama>")
endforeach()

# kill -9 in the middle of every folder writer (tests/bad_inputs/test_interrupted_writers.py).
add_test(NAME bad_inputs.interrupted_writers
         COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/bad_inputs/test_interrupted_writers.py)
set_tests_properties(bad_inputs.interrupted_writers PROPERTIES COST 160
                     ENVIRONMENT "${DAMA_TEST_ENVIRONMENT};DAMA_EXECUTABLE=$<TARGET_FILE:dama>")

# `dama view` in a real browser (tests/viewer/): a fixture avatar made by the `dama` executable,
# then node's test runner driving Debian's chromium through puppeteer-core (viewer/node_modules).
find_program(DAMA_NODE node)
if(DAMA_NODE)
  set(viewer_fixture ${CMAKE_CURRENT_BINARY_DIR}/viewer_fixture)
  add_test(NAME viewer.fixture
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/viewer/make_fixture.sh $<TARGET_FILE:dama>
                   ${viewer_fixture})
  set_tests_properties(viewer.fixture PROPERTIES FIXTURES_SETUP viewer COST 120
                       ENVIRONMENT "${DAMA_TEST_ENVIRONMENT}")
  add_test(NAME viewer.browser
           COMMAND ${DAMA_NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/viewer/viewer.test.mjs)
  set_tests_properties(viewer.browser PROPERTIES FIXTURES_REQUIRED viewer COST 110
                       ENVIRONMENT "${DAMA_TEST_ENVIRONMENT};DAMA_EXECUTABLE=$<TARGET_FILE:dama>;DAMA_VIEWER_FIXTURE=${viewer_fixture}")
else()
  message(WARNING "dama: node not found: the viewer's browser test is not run (scripts/setup.sh installs it)")
endif()

# scripts/convert_4ddress.py (4D-DRESS → a mesh, per-face labels and body.npz for dama import).
add_test(NAME scripts.convert_4ddress
         COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_convert_4ddress.py)

# The CUDA kernels against the CPU kernels (tests/cuda/): skipped (exit 77) without a usable GPU.
if(TARGET test_cuda_kernels)
  add_test(NAME cuda.kernels COMMAND test_cuda_kernels)
  set_tests_properties(cuda.kernels PROPERTIES SKIP_RETURN_CODE 77)
endif()

# The same check on the CUDA kernels' own sources compiled as C++ against a host emulation of the
# CUDA runtime (tests/cuda/emulation/): their logic checked on every machine, GPU or not.
# In the sanitizer build too: AddressSanitizer then catches a kernel reading past a buffer.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND NOT DAMA_FUZZ)
  add_library(dama_cuda_emulation STATIC cuda/emulation/emulation.cpp
              cuda/emulation/raster_cuda_emulated.cpp cuda/emulation/anchor_cuda_emulated.cpp)
  # Its cuda_runtime.h and cub/cub.cuh before any CUDA toolkit's.
  target_include_directories(dama_cuda_emulation BEFORE PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cuda/emulation
                                                               ${PROJECT_SOURCE_DIR}/src)
  # As nvcc --fmad=false. CUDA's #pragma unroll means nothing to the host compiler, and the .cu
  # files, included, read as headers whose types use their own anonymous namespaces.
  target_compile_options(dama_cuda_emulation PUBLIC -ffp-contract=off -Wno-unknown-pragmas
                                                    -Wno-subobject-linkage)

  add_executable(test_cuda_kernels_emulated cuda/test_cuda_kernels.cpp)
  target_include_directories(test_cuda_kernels_emulated PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(test_cuda_kernels_emulated PRIVATE dama_cuda_emulation
                                                           dama_raster_cpu_standalone)
  add_test(NAME cuda.kernels_emulated COMMAND test_cuda_kernels_emulated)
  # Fibers in ascending and in descending thread order: a missing barrier shows in one of them.
  add_test(NAME cuda.kernels_emulated_descending COMMAND test_cuda_kernels_emulated)
  set_tests_properties(cuda.kernels_emulated PROPERTIES COST 100)  # ~35 s each: started early
  set_tests_properties(cuda.kernels_emulated_descending PROPERTIES COST 100
                       ENVIRONMENT "DAMA_CUDA_EMULATION_ORDER=descending")

  # The emulation itself against CUDA's specified behaviour.
  add_executable(test_cuda_emulation cuda/emulation/test_cuda_emulation.cpp)
  target_link_libraries(test_cuda_emulation PRIVATE dama_cuda_emulation GTest::gtest_main)
  gtest_discover_tests(test_cuda_emulation DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60)
else()
  message(STATUS "dama: the CUDA kernels' host emulation (x86-64, not in the fuzzing build) is not built")
endif()

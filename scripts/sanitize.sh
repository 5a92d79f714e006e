#!/usr/bin/env bash
# Builds the library, the dama executable and the test suite with AddressSanitizer and
# UndefinedBehaviorSanitizer (GCC, a separate build folder) and runs the whole CTest suite there.
# Any sanitizer report fails the run (halt_on_error for ASan, no recovery for UBSan).
#   scripts/sanitize.sh                     build into build-sanitize/ and run every test
#   scripts/sanitize.sh -R recon            pass further arguments to ctest
#   DAMA_SANITIZE_DIR=dir scripts/sanitize.sh
# The Python module is not built here: an instrumented extension would need libasan preloaded into
# the interpreter. libtorch itself is not instrumented; only dama's own code is checked.
set -euo pipefail
cd "$(dirname "$0")/.."
DAMA_SETUP_NO_BUILD=1 scripts/setup.sh

build_dir="${DAMA_SANITIZE_DIR:-build-sanitize}"
flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1"
start=$(date +%s)
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DDAMA_BUILD_BENCH=OFF -DDAMA_PYTHON=OFF \
    -DDAMA_SANITIZE=ON \
    -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
    -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined"
fi
cmake --build "$build_dir" -j "$(nproc)"
built=$(date +%s)

# libtorch and libgomp keep some allocations alive until exit on purpose (operator registries,
# thread pools); the leak check would report those, not dama's, so it is off. Everything else
# (heap/stack overflows, use after free, double free, UB) stops the test with a report.
export ASAN_OPTIONS="detect_leaks=0:halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=0:strict_string_checks=1:check_initialization_order=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# The instrumented dama runs 5-20 times slower: the Python tests' timeouts scale with it, and a
# test may take up to two hours (the end-to-end reconstruction took 27 minutes here).
export DAMA_TEST_TIMEOUT_SCALE="${DAMA_TEST_TIMEOUT_SCALE:-20}"
status=0
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)" --no-tests=error --timeout 7200 "$@" ||
  status=$?
echo "sanitize: build $((built - start)) s, tests $(($(date +%s) - built)) s, ctest exit $status"
exit $status

#!/usr/bin/env bash
# The GPU checks of the CUDA rasterizer, as one short run on a machine with an NVIDIA GPU, nvcc,
# CMake and a C++ compiler (none of dama's Debian libraries are needed): builds the kernels, the
# standalone CPU kernels they are compared with, test_cuda_kernels and bench_cuda_rasterizer
# (DAMA_KERNELS_ONLY=ON, no libtorch), runs the comparison and the benchmark, and writes
#   $OUT/device_check.log    everything printed
#   $OUT/device_check.json   {"kernels": <test_cuda_kernels --json>, "bench": <bench_cuda_rasterizer --json>,
#                             "reconstruction": why it was not run}
# Exit status: that of the kernel comparison (0 passed, 1 failed, 77 no GPU); 2 when the build fails.
#   OUT=/tmp/out scripts/device_check.sh
set -uo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-device_check_out}"
mkdir -p "$out"
log="$out/device_check.log"
build_dir="${DAMA_DEVICE_BUILD_DIR:-build-device}"
: > "$log"
say() { echo "$@" | tee -a "$log"; }

say "device_check: $(date -u +%FT%TZ) on $(hostname)"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 | tee -a "$log"
nvcc --version 2>&1 | tail -1 | tee -a "$log"

generator=()
command -v ninja > /dev/null && generator=(-G Ninja)
start=$(date +%s)
if ! { cmake -S . -B "$build_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DDAMA_KERNELS_ONLY=ON \
         -DCMAKE_CUDA_ARCHITECTURES="${DAMA_CUDA_ARCHITECTURES:-90}" &&
       cmake --build "$build_dir" -j "$(nproc)"; } >> "$log" 2>&1; then
  say "device_check: the build failed (the end of $log says why)"
  tail -40 "$log"
  exit 2
fi
say "device_check: built in $(($(date +%s) - start)) s"

"$build_dir/test_cuda_kernels" --json "$out/kernels.json" 2>&1 | tee -a "$log"
kernels_status=${PIPESTATUS[0]}
"$build_dir/bench_cuda_rasterizer" --json "$out/bench.json" 2>&1 | tee -a "$log"

reconstruction="not run: the reconstruction has no --device yet, and this script builds the kernels alone (dama itself needs its Debian libraries there; docs/rasterizer.md)"
say "device_check: paper-preset reconstruction $reconstruction"
{
  printf '{"kernels": %s, "bench": %s, "reconstruction": "%s", "kernels_exit_status": %d}\n' \
    "$(cat "$out/kernels.json" 2> /dev/null || echo null)" \
    "$(cat "$out/bench.json" 2> /dev/null || echo null)" "$reconstruction" "$kernels_status"
} > "$out/device_check.json"
say "device_check: figures in $out/device_check.json"
exit "$kernels_status"

#!/usr/bin/env bash
# The GPU checks, as short runs on a machine with an NVIDIA GPU, nvcc, CMake, a C++ compiler and
# PyTorch (a CUDA libtorch), in up to three phases:
#   kernels  the CUDA rasterizer kernels, the standalone CPU kernels they are compared with,
#            test_cuda_kernels and bench_cuda_rasterizer (DAMA_KERNELS_ONLY=ON, no libtorch):
#            the comparison (its scenes and the benchmark's 1024² body) and the benchmark
#   dama     all of dama against PyTorch's libtorch and the Debian libraries that
#            scripts/device_deps.sh gathered into build-device-deps/ (carry it there), then the
#            tests that compare CUDA with the CPU (the *Cuda* tests of the rasterizer, the
#            anchored-to-world map, stage 3, the body model and its sparse products, the body-fit
#            refinement and the composition)
#   paper    a synthetic subject at 1024² (dama synth, into build-device-work/) and a timed
#            `paper`-preset reconstruction of it with --device cuda (limit DAMA_DEVICE_PAPER_SECONDS,
#            default 420, and no later than the budget allows), then dama eval --device cuda
#   smoke    the device paths the paper phase leaves out, each once on a 96² subject with the
#            `test` preset and --device cuda: the joint step with a moving body, a resumed run,
#            eval, animate and the 2DGS baseline (about a minute; after the paper phase only when
#            60 s of the budget are left)
# within a budget of DAMA_DEVICE_BUDGET_SECONDS (default 560) from its start: a phase that cannot
# finish in what is left is not started (the paper phase needs 150 s), and writes
#   $OUT/device_check.log    everything printed, as it is printed
#   $OUT/device_check.json   {"kernels": <test_cuda_kernels --json>, "bench": <bench_cuda_rasterizer --json>,
#                             "kernels_exit_status", "dama": <phase status>, "paper": <phase status,
#                             seconds, summary (stage seconds), metrics>, "smoke": <each step's exit
#                             status and seconds>}, rewritten after each phase
#   $OUT/paper_progress.log  the reconstruction's progress lines (stage, iteration, rate, ETA)
#   $OUT/paper_summary.json, $OUT/paper_metrics.json
# Exit status: that of the kernel comparison (0 passed, 1 failed, 77 no GPU; 0 without that
# phase); 2 when a build fails.
#   OUT=/tmp/out scripts/device_check.sh [kernels] [dama] [paper] [smoke]   (default: all four)
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
out="${OUT:-device_check_out}"
mkdir -p "$out"
log="$out/device_check.log"
build_dir="${DAMA_DEVICE_BUILD_DIR:-build-device}"
: > "$log"
say() { echo "$@" | tee -a "$log"; }
script_start=$(date +%s)
seconds_left() { echo $((${DAMA_DEVICE_BUDGET_SECONDS:-560} - ($(date +%s) - script_start))); }

say "device_check: $(date -u +%FT%TZ) on $(hostname)"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 | tee -a "$log"
nvcc --version 2>&1 | tail -1 | tee -a "$log"

if [ $# -eq 0 ]; then phases=(kernels dama paper smoke); else phases=("$@"); fi
# The figures so far into device_check.json (after every phase: a run cut short keeps them).
write_figures() {
  printf '{"kernels": %s, "bench": %s, "kernels_exit_status": %s, "dama": %s, "paper": %s, "smoke": %s}\n' \
    "$(cat "$out/kernels.json" 2> /dev/null || echo null)" \
    "$(cat "$out/bench.json" 2> /dev/null || echo null)" "$kernels_status" "$dama_status" \
    "$paper_status" "$smoke_status" > "$out/device_check.json"
}
has() { [[ " ${phases[*]} " == *" $1 "* ]]; }
generator=()
command -v ninja > /dev/null && generator=(-G Ninja)
exit_status=0
kernels_status=null
dama_status='"not run"'
paper_status='"not run"'
smoke_status='"not run"'

if has kernels; then
  start=$(date +%s)
  if ! { cmake -S . -B "$build_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
           -DDAMA_KERNELS_ONLY=ON -DCMAKE_CUDA_ARCHITECTURES="${DAMA_CUDA_ARCHITECTURES:-90}" &&
         cmake --build "$build_dir" -j "$(nproc)"; } >> "$log" 2>&1; then
    say "device_check: the build of the kernels failed (the end of $log says why)"
    tail -40 "$log"
    exit 2
  fi
  say "device_check: kernels built in $(($(date +%s) - start)) s"
  "$build_dir/test_cuda_kernels" --json "$out/kernels.json" --body 1024:200000 2>&1 | tee -a "$log"
  kernels_status=${PIPESTATUS[0]}
  exit_status=$kernels_status
  "$build_dir/bench_cuda_rasterizer" --json "$out/bench.json" 2>&1 | tee -a "$log"
fi
write_figures

deps="$PWD/${DAMA_DEVICE_DEPS:-build-device-deps}"
deps_lib="$deps/lib/x86_64-linux-gnu"
full_dir="${DAMA_DEVICE_FULL_DIR:-build-device-full}"
dama="$full_dir/apps/dama/dama"
if has dama || has paper; then
  export PATH="$deps/bin:$PATH" PKG_CONFIG_LIBDIR="$deps_lib/pkgconfig"
fi
# Runs one of the programs built against the prefix, which load its libraries (and those load
# more of them). Only these: the machine's own programs (cmake, python3) keep their libraries.
with_deps() { LD_LIBRARY_PATH="$deps_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" "$@"; }
if has dama; then
  torch_prefix="$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)' 2>> "$log")"
  say "device_check: torch $(python3 -c 'import torch; print(torch.__version__, "CUDA",
    torch.version.cuda, "cxx11 ABI", torch.compiled_with_cxx11_abi())' 2>&1)"
  # Torch's CMake computes -gencode flags for CUDA code from TORCH_CUDA_ARCH_LIST (else from the
  # GPU it detects, or a default list); dama's kernels keep their own (CMakeLists.txt), so the
  # list only spares it the detection.
  export TORCH_CUDA_ARCH_LIST="${DAMA_TORCH_CUDA_ARCH_LIST:-9.0+PTX}"
  start=$(date +%s)
  if [ ! -d "$deps" ]; then
    dama_status='"not run: no build-device-deps/ (scripts/device_deps.sh, then carry it)"'
  elif ! { cmake -S . -B "$full_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
             -DCMAKE_PREFIX_PATH="$deps;$torch_prefix" -DDAMA_BUILD_BENCH=OFF -DDAMA_PYTHON=OFF \
             -DCMAKE_EXE_LINKER_FLAGS="-Wl,-rpath-link,$deps_lib" \
             -DCMAKE_CUDA_ARCHITECTURES="${DAMA_CUDA_ARCHITECTURES:-90}" \
             -DTORCH_CUDA_ARCH_LIST="$TORCH_CUDA_ARCH_LIST" &&
           cmake --build "$full_dir" -j "$(nproc)" \
             --target dama test_render_rasterize test_model_anchored test_recon_stage3 \
             test_body_smplx test_body_sparse_product test_recon_body_refinement \
             test_compose; } >> "$log" 2>&1; then
    say "device_check: the build of dama failed (the end of $log says why)"
    tail -60 "$log"
    dama_status='"build failed"'
    exit_status=2
  else
    say "device_check: dama built in $(($(date +%s) - start)) s"
    with_deps "$full_dir/tests/test_render_rasterize" --gtest_filter='*Cuda*:*Device*' 2>&1 | tee -a "$log"
    rasterize_status=${PIPESTATUS[0]}
    dama_status="{\"rasterize_tests\": $rasterize_status"
    for t in test_model_anchored test_recon_stage3 test_body_smplx test_body_sparse_product \
      test_recon_body_refinement test_compose; do
      with_deps "$full_dir/tests/$t" --gtest_filter='*Cuda*' 2>&1 | tee -a "$log"
      dama_status="$dama_status, \"$t\": ${PIPESTATUS[0]}"
    done
    dama_status="$dama_status}"
  fi
  write_figures
fi
if has paper; then
  left=$(seconds_left)
  if [ ! -x "$dama" ]; then
    paper_status='"not run: dama is not built (phase dama)"'
  elif [ "$left" -lt 150 ]; then
    paper_status="\"not run: $left s of the budget left\""
  else
    w="${DAMA_DEVICE_WORK:-build-device-work}"
    rm -rf "$w/avatar"
    start=$(date +%s)
    [ -f "$w/data/scene.json" ] || with_deps "$dama" --quiet synth --subject 0 --res 1024 --fit-noise-deg 0 \
      --fit-noise-shape 0 --fit-noise-transl 0 --out "$w/data" >> "$log" 2>&1
    say "device_check: synthetic subject at 1024² in $(($(date +%s) - start)) s"
    # What is left after the evaluation's 60 s, and no more than the phase's own limit.
    limit=$(($(seconds_left) - 60))
    [ "$limit" -gt "${DAMA_DEVICE_PAPER_SECONDS:-420}" ] && limit=${DAMA_DEVICE_PAPER_SECONDS:-420}
    start=$(date +%s)
    with_deps timeout "$limit" "$dama" reconstruct --data "$w/data" --out "$w/avatar" --preset paper \
      --device cuda 2>&1 | tr '\r' '\n' > "$out/paper_progress.log"
    rc=${PIPESTATUS[0]}
    seconds=$(($(date +%s) - start))
    say "device_check: paper preset at 1024², exit $rc after $seconds s (limit $limit s)"
    tail -25 "$out/paper_progress.log" >> "$log"
    summary=null
    metrics=null
    if [ "$rc" = 0 ]; then
      cp "$w/avatar/summary.json" "$out/paper_summary.json" && summary="$(cat "$out/paper_summary.json")"
      if with_deps timeout "$(($(seconds_left) > 30 ? $(seconds_left) : 30))" "$dama" eval \
           --avatar "$w/avatar" --data "$w/data" --device cuda >> "$log" 2>&1; then
        cp "$w/avatar/metrics.json" "$out/paper_metrics.json" && metrics="$(cat "$out/paper_metrics.json")"
      fi
    fi
    paper_status="{\"exit_status\": $rc, \"seconds\": $seconds, \"limit_seconds\": $limit, \"summary\": $summary, \"metrics\": $metrics}"
  fi
  write_figures
fi
if has smoke; then
  left=$(seconds_left)
  if [ ! -x "$dama" ]; then
    smoke_status='"not run: dama is not built (phase dama)"'
  elif [ "$left" -lt 60 ]; then
    smoke_status="\"not run: $left s of the budget left\""
  else
    smoke="${DAMA_DEVICE_WORK:-build-device-work}/smoke"
    rm -rf "$smoke"
    mkdir -p "$smoke"
    echo '{"stage3": {"joint_body": true}}' > "$smoke/joint_body.json"
    # Each step: its name, then the arguments of dama; all run, in order, whatever one exits with.
    steps=(
      "synth|synth --subject 0 --res 96 --out $smoke/data"
      "reconstruct_joint_body|reconstruct --data $smoke/data --out $smoke/avatar --preset test --config $smoke/joint_body.json --device cuda"
      "resume|reconstruct --data $smoke/data --out $smoke/avatar --preset test --config $smoke/joint_body.json --device cuda --resume"
      "eval|eval --avatar $smoke/avatar --data $smoke/data --device cuda"
      "animate|animate --avatar $smoke/avatar --motion $smoke/data/body.npz --out $smoke/animation --res 128 --no-video --device cuda"
      "baseline_2dgs|reconstruct --data $smoke/data --out $smoke/avatar_2dgs --preset test --method 2dgs --device cuda"
    )
    results=""
    for step in "${steps[@]}"; do
      name="${step%%|*}"
      start=$(date +%s)
      # shellcheck disable=SC2086  # the command line is split into words on purpose
      with_deps timeout "$(($(seconds_left) > 10 ? $(seconds_left) : 10))" "$dama" --quiet ${step#*|} \
        >> "$log" 2>&1
      rc=$?
      seconds=$(($(date +%s) - start))
      say "device_check: smoke $name, exit $rc after $seconds s"
      results="${results:+$results, }\"$name\": {\"exit_status\": $rc, \"seconds\": $seconds}"
    done
    smoke_status="{$results}"
  fi
  write_figures
fi
say "device_check: figures in $out/device_check.json after $(($(date +%s) - script_start)) s"
exit "$exit_status"

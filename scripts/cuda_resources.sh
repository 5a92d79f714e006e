#!/usr/bin/env bash
# What the compiler gives each of dama's CUDA kernels, read without a GPU: registers, shared
# memory, stack frame (per-thread local memory) and spills, from ptxas's report for one
# architecture (default 90, the build's default). CUB's own kernels are left out.
#   scripts/cuda_resources.sh [ARCH]
set -euo pipefail
cd "$(dirname "$0")/.."
arch="${1:-90}"
command -v nvcc > /dev/null || { echo "cuda_resources: no nvcc on PATH" >&2; exit 2; }
report="$(mktemp)"
trap 'rm -f "$report" "$report.o"' EXIT
printf '%-14s %-36s %5s %7s %6s %6s\n' file kernel regs smem stack spills
for source in src/dama/render/cuda/raster_cuda.cu src/dama/model/cuda/anchor_cuda.cu; do
  nvcc -std=c++17 -O3 --fmad=false -arch="sm_$arch" -Isrc -Xptxas -v -c "$source" \
    -o "$report.o" 2> "$report"
  # Per kernel ptxas prints "Compiling entry function 'NAME'", then "N bytes stack frame, S bytes
  # spill stores, L bytes spill loads", then "Used R registers, ..., M bytes smem".
  awk -v OFS='\t' '
    /Compiling entry function/ { name = $0; sub(/^[^\047]*\047/, "", name); sub(/\047.*/, "", name) }
    /bytes stack frame/ { stack = $1; spills = $5 + $9 }
    /Used [0-9]+ registers/ {
      regs = $0; sub(/.*Used /, "", regs); sub(/ registers.*/, "", regs)
      smem = 0; if (match($0, /[0-9]+ bytes smem/)) smem = substr($0, RSTART, RLENGTH - 11)
      if (name !~ /cub/) print name, regs, smem, stack, spills
    }' "$report" | c++filt |
    sed -E 's/^void //; s/dama::[a-z]+::(cuda|cpu|kernels)::(\(anonymous namespace\)::)?//g; s/\([^\t]*\)\t/\t/' |
    awk -F'\t' -v file="$(basename "$source")" \
      '{ printf "%-14s %-36s %5s %7s %6s %6s\n", file, $1, $2, $3, $4, $5 }'
done

#!/usr/bin/env bash
# docs/synth_montage.png: the first training view (RGB, then label masks) of subjects 0..5.
# Usage: scripts/synth_montage.sh [build/apps/dama/dama] [docs/synth_montage.png]
set -euo pipefail
dama=${1:-build/apps/dama/dama}
out=${2:-docs/synth_montage.png}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
rgb=() masks=()
for k in 0 1 2 3 4 5; do
  "$dama" --quiet synth --subject "$k" --res 384 --train-views 4 --test-views 1 --samples 1000 \
    --out "$work/s$k"
  rgb+=("$work/s$k/images/train_000.png")
  masks+=("$work/s$k/masks/train_000.png")
done
"$dama" montage --cols 6 --scale 0.75 --out "$out" "${rgb[@]}" "${masks[@]}"
echo "wrote $out"

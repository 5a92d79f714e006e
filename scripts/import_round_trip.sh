#!/usr/bin/env bash
# The import round trip of docs/import.md: each subject made by `dama synth` (256², exact fit,
# with --export-glb), and the same subject imported from that GLB with its body fitted from
# nothing; both reconstructed with the `fast` preset and evaluated against their own gt/.
#   scripts/import_round_trip.sh OUT_DIR [SUBJECTS...]   (default subject: 0)
# Writes OUT_DIR/{synth,import}<k>/ (datasets), OUT_DIR/avatar_{synth,import}<k>/ and
# OUT_DIR/table_{synth,import}<k>.md + metrics_*.json; prints the times.
set -euo pipefail
out="${1:?usage: import_round_trip.sh OUT_DIR [SUBJECTS...]}"
shift
subjects=("${@:-0}")
dama="$(realpath "${DAMA:-$(dirname "$0")/../build/apps/dama/dama}")"
mkdir -p "$out"
cd "$out"
for s in "${subjects[@]}"; do
  "$dama" --quiet synth --subject "$s" --res 256 --fit-noise-deg 0 --fit-noise-shape 0 \
    --fit-noise-transl 0 --export-glb --overwrite --out "synth$s"
  /usr/bin/time -f "import $s: %e s" "$dama" --quiet import --mesh "synth$s/subject.glb" \
    --res 256 --overwrite --out "import$s"
  for d in "synth$s" "import$s"; do
    /usr/bin/time -f "reconstruct $d: %e s" "$dama" --quiet reconstruct --data "$d" \
      --out "avatar_$d" --preset fast
    "$dama" --quiet eval --avatar "avatar_$d" --data "$d" --out "metrics_$d.json" > "table_$d.md"
  done
done

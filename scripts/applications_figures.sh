#!/usr/bin/env bash
# Makes the application figures under docs/ from the synthetic subjects 0, 1 and 2 (reconstructed
# with `dama demo`, reused when present): a jacket transfer before/after refinement, a reorder,
# hair transfer, three animation frames, and the garment meshes. Usage:
#   scripts/applications_figures.sh [WORK_DIR (default dama_figures)]
set -euo pipefail
cd "$(dirname "$0")/.."
dama=build/apps/dama/dama
work=${1:-dama_figures}
mkdir -p "$work"
for s in 0 1 2; do
  [ -f "$work/demo$s/avatar/avatar.json" ] || $dama demo --subject "$s" --out "$work/demo$s"
done
a0=$work/demo0/avatar a1=$work/demo1/avatar a2=$work/demo2/avatar
rm -rf "$work"/jacket "$work"/jacket_prev "$work"/jacket_meshes "$work"/reordered "$work"/reordered_via_transfer \
  "$work"/reorder_views "$work"/hair "$work"/hair_prev "$work"/anim
# Subject 2's jacket onto subject 1 (over its long-sleeve), then the long-sleeve over the jacket.
$dama transfer --from "$a2" --layer outer --to "$a1" --out "$work/jacket" --previews "$work/jacket_prev"
$dama layers --avatar "$work/jacket" --order outer,upper --out "$work/reordered"
$dama transfer --from "$a0" --layer hair --to "$a1" --out "$work/hair" --previews "$work/hair_prev"
/usr/bin/python3 scripts/example_motion.py "$work/motion.npz"
$dama animate --avatar "$work/jacket" --motion "$work/motion.npz" --frames 0:60:20 --res 384 --out "$work/anim"
$dama mesh --avatar "$work/jacket" --glb --out "$work/jacket_meshes"
p=$work/jacket_prev
$dama montage --cols 3 --out docs/transfer_jacket.png \
  "$p/naive_front.png" "$p/stacked_front.png" "$p/refined_front.png" \
  "$p/naive_back.png" "$p/stacked_back.png" "$p/refined_back.png"
# The reorder: the same framing, before (jacket outside) and after (long-sleeve outside).
mkdir -p "$work/reorder_views"
for side in front back; do cp "$p/refined_$side.png" "$work/reorder_views/jacket_outside_$side.png"; done
$dama transfer --from "$a2" --layer outer --to "$a1" --order outer,upper --out "$work/reordered_via_transfer" \
  --previews "$work/reorder_views/shirt_outside"
v=$work/reorder_views
$dama montage --cols 2 --out docs/reorder_shirt_jacket.png \
  "$v/jacket_outside_front.png" "$v/shirt_outside/refined_front.png" \
  "$v/jacket_outside_back.png" "$v/shirt_outside/refined_back.png"
h=$work/hair_prev
$dama montage --cols 2 --out docs/transfer_hair.png "$h/naive_back.png" "$h/refined_back.png"
f=$work/anim/frames
$dama montage --cols 3 --out docs/animation_frames.png "$f/frame_00000.png" "$f/frame_00001.png" "$f/frame_00002.png"
echo "figures written to docs/; reports in $work/*/compose.json, $work/anim/animation.json, $work/jacket_meshes/report.json"

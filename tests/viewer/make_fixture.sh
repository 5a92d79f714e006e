#!/usr/bin/env bash
# The viewer test's inputs: a small avatar (the `test` preset, shortened, at 64²); `long`, the
# same avatar whose upper garment also covers the trousers' faces (a long shirt, to transfer and
# to tuck in: the reconstructed upper and lower layers share no face); and a two-frame motion
# (rest pose, then both arms lowered).
#   make_fixture.sh DAMA_EXECUTABLE OUT_DIR
set -euo pipefail
dama="$1"
out="$2"
rm -rf "$out"
mkdir -p "$out"
cat > "$out/config.json" << 'JSON'
{"resolution": 64, "builtin_faces": 12000, "stage1": {"iterations": 60, "body_iterations": 10},
 "stage3": {"iterations_per_layer": 10, "joint_iterations": 10}}
JSON
"$dama" --quiet synth --subject 0 --res 64 --train-views 4 --test-views 1 --samples 2000 --body-faces 12000 \
  --fit-noise-deg 0 --fit-noise-shape 0 --fit-noise-transl 0 --out "$out/data"
"$dama" --quiet reconstruct --preset test --config "$out/config.json" --data "$out/data" \
  --out "$out/avatar"
/usr/bin/python3 - "$out" << 'PY'
import json
import shutil
import sys
import numpy as np

out = sys.argv[1]
shutil.copytree(f"{out}/avatar", f"{out}/long")
upper = dict(np.load(f"{out}/long/layers/upper.npz"))
lower = dict(np.load(f"{out}/long/layers/lower.npz"))
lower["color"][:] = upper["color"].mean(axis=0)
long = {k: np.concatenate([upper[k], lower[k]]) for k in upper}
np.savez(f"{out}/long/layers/upper.npz", **long)
avatar = json.load(open(f"{out}/long/avatar.json"))
for layer in avatar["layers"]:
    if layer["name"] == "upper":
        layer["gaussians"] = int(long["face_id"].shape[0])
json.dump(avatar, open(f"{out}/long/avatar.json", "w"))

poses = np.zeros((2, 165))
# Body joints start at column 3 (after the global orientation): shoulders are joints 16 and 17.
poses[1, 3 * 16 + 2] = -1.2
poses[1, 3 * 17 + 2] = 1.2
np.savez(f"{out}/motion.npz", poses=poses, trans=np.zeros((2, 3)), betas=np.zeros(16),
         mocap_frame_rate=np.array(10.0))
PY

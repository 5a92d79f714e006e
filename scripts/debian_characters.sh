#!/usr/bin/env bash
# The "Characters Debian ships" table of docs/import.md: three human figures of Debian's
# assimp-testmodels package (downloaded and unpacked here, not installed), each imported at 256²,
# reconstructed with the `fast` preset and evaluated against its own gt/.
#   scripts/debian_characters.sh OUT_DIR
# Writes OUT_DIR/data_<name>/ (datasets with fit.json), OUT_DIR/avatar_<name>/ (with
# metrics.json) and OUT_DIR/table_<name>.md; also avatar_human_skin_from_hull/.
set -euo pipefail
out="${1:?usage: debian_characters.sh OUT_DIR}"
dama="$(realpath "${DAMA:-$(dirname "$0")/../build/apps/dama/dama}")"
mkdir -p "$out"
cd "$out"
if [ ! -d assimp-testmodels ]; then
  apt-get download assimp-testmodels
  dpkg -x assimp-testmodels_*.deb assimp-testmodels
fi
models="$PWD/assimp-testmodels/usr/share/assimp/models"
run() {  # name mesh [import options...]
  local name=$1 mesh=$2
  shift 2
  "$dama" --threads 1 --quiet import --mesh "$models/$mesh" --res 256 "$@" --overwrite \
    --out "data_$name"  # a poor fit is a warning: the dataset is still written
  "$dama" --threads 1 --quiet reconstruct --data "data_$name" --out "avatar_$name" --preset fast
  "$dama" --threads 1 eval --avatar "avatar_$name" --data "data_$name" > "table_$name.md"
  grep -E '"(start|skin_to_body_mean_mm|skin_to_body_p95_mm|body_outside_clothing_percent|body_outside_skin_percent|verdict)"' \
    "data_$name/fit.json"
  head -3 "table_$name.md"
}
rm -rf avatar_human avatar_fixit avatar_bcn avatar_human_skin_from_hull
run human Collada/human.zae --ignore '*eyes*'
run fixit IQM/mrfixit.iqm --scale 0.22
run bcn X/BCN_Epileptic.X --up -z
echo '{"stage3": {"skin_from_hull": true}}' > skin_from_hull.json
"$dama" --threads 1 --quiet reconstruct --data data_human --out avatar_human_skin_from_hull \
  --preset fast --config skin_from_hull.json
"$dama" --threads 1 eval --avatar avatar_human_skin_from_hull --data data_human |
  tee table_human_skin_from_hull.md | head -3

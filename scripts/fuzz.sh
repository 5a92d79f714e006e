#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ (clang-14, -fsanitize=fuzzer,address,undefined, in
# build-fuzz/, apart from the normal build) and runs each for SECONDS from a seed corpus of files
# written by dama's own writers (a tiny `dama synth` dataset, a `test`-preset avatar and its
# skinned garment GLB, a body OBJ, a JPEG montage, an AMASS motion) and the inputs it found before
# (tests/bad_inputs/fuzz_regressions/). Corpora grow in build-fuzz/corpus/<target>/;
# a crashing input is kept as build-fuzz/crashes/<target>-crash-<sha1>.
#   scripts/fuzz.sh [SECONDS] [TARGET...]   (default 60 s each, every target)
#   scripts/fuzz.sh --smoke                 (CI: every target a fixed number of inputs, seed 1,
#                                            from its seeds alone)
# Prints per target: seconds, executions, executions/s, crashes, UndefinedBehaviorSanitizer
# reports (in dama's code / in system headers); exits 1 on a crash or a report in dama's code.
set -euo pipefail
cd "$(dirname "$0")/.."
all=(npz npy ply_mesh splat_ply obj image body_params amass gltf dataset)
# Inputs per target in --smoke: about 3-8 s each here (docs/hardening.md).
declare -A smoke_runs=([npz]=15000 [npy]=30000 [ply_mesh]=8000 [splat_ply]=10000 [obj]=3000
  [image]=3000 [body_params]=10000 [amass]=20000 [gltf]=1500 [dataset]=20000)
# A leak inside assimp's glTF importer (suppressed in fuzz/lsan.supp) on most malformed inputs made
# libFuzzer scan the whole heap after each of them (60 % of the target's time): the glTF target
# checks leaks once, when it ends, and may grow by what assimp leaks (3-7 KB an input: 12 GB
# holds over a million inputs)
# (docs/hardening.md).
declare -A target_flags=([gltf]="-detect_leaks=0 -rss_limit_mb=12288")
smoke=0
if [ "${1:-}" = --smoke ]; then
  smoke=1
  shift
  targets=("${all[@]}")
else
  seconds="${1:-60}"
  shift || true
  targets=("${@:-${all[@]}}")
fi

build_dir="${DAMA_FUZZ_DIR:-build-fuzz}"
seeds="$build_dir/seeds"
# The normal build (its dama writes the seeds) only when the seeds are still to be made.
[ -f "$seeds/.complete" ] && no_build=1 || no_build=0
DAMA_SETUP_NO_BUILD=$no_build DAMA_SETUP_EXTRA_PACKAGES="clang-14 libclang-rt-14-dev" \
  scripts/setup.sh > /dev/null
dama="$PWD/build/apps/dama/dama"
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  CXX=clang++-14 cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DDAMA_FUZZ=ON \
    -DDAMA_BUILD_TESTS=OFF -DDAMA_BUILD_BENCH=OFF -DDAMA_PYTHON=OFF > /dev/null
fi
cmake --build "$build_dir" --target fuzz_all -j "$(nproc)"

if [ ! -f "$seeds/.complete" ]; then
  rm -rf "$seeds" && mkdir -p "$seeds"
  w="$(mktemp -d)"
  trap 'rm -rf "$w"' EXIT
  "$dama" --quiet synth --subject 0 --res 24 --train-views 2 --test-views 1 --samples 64 \
    --supersample 1 --body-faces 2000 --out "$w/data"
  "$dama" --quiet --threads 1 reconstruct --data "$w/data" --out "$w/avatar" --preset test
  "$dama" --quiet mesh --avatar "$w/avatar" --layers shoes --glb --out "$w/mesh" > /dev/null
  "$dama" --quiet body --faces 2000 --out "$w/body.obj"
  "$dama" --quiet body --faces 2000 --out "$w/body.ply"
  "$dama" --quiet montage --out "$w/montage.jpg" "$w/data/images/train_000.png"
  /usr/bin/python3 scripts/example_motion.py "$w/motion.npz" --frames 4
  /usr/bin/python3 - "$w/data/body.npz" "$w/body.json" << 'PY'
import json, sys
import numpy as np
z = np.load(sys.argv[1])
json.dump({k: (z[k].tolist() if z[k].dtype.kind != "U" else str(z[k])) for k in z.files},
          open(sys.argv[2], "w"))
PY
  for t in "${all[@]}"; do mkdir -p "$seeds/$t"; done
  cp "$w/data/body.npz" "$w/avatar/face_labels.npz" "$w/avatar/layers/hair.npz" "$seeds/npz/"
  cp "$w/data/gt/face_labels.npy" "$seeds/npy/"
  cp "$w/body.ply" "$w/data/gt/samples_hair.ply" "$seeds/ply_mesh/"
  cp "$w/avatar/export/canonical/hair.ply" "$seeds/splat_ply/"
  cp "$w/body.obj" "$seeds/obj/"
  cp "$w/data/images/train_000.png" "$seeds/image/rgba.png"
  cp "$w/data/masks/train_000.png" "$seeds/image/mask.png"
  cp "$w/montage.jpg" "$seeds/image/"
  cp "$w/data/body.npz" "$w/body.json" "$seeds/body_params/"
  cp "$w/motion.npz" "$seeds/amass/"
  cp "$w/mesh/shoes.glb" "$seeds/gltf/"  # skinned; the synth subject's GLB is 16 times larger
  cp "$w/data/scene.json" "$seeds/dataset/"
  cp -r "$w/data" "$seeds/dataset_folder"
  touch "$seeds/.complete"
fi
export DAMA_FUZZ_DATASET="$PWD/$seeds/dataset_folder"

# Every input a fuzzer has found (the catalogue's tests/bad_inputs/fuzz_regressions/) seeds the
# target that found it again, so each run also re-reads every past finding.
regressions="$build_dir/regressions"
rm -rf "$regressions"
/usr/bin/python3 - tests/bad_inputs/fuzz_regressions "$regressions" "${all[@]}" << 'PY'
import json, os, shutil, sys
src, dst, targets = sys.argv[1], sys.argv[2], sys.argv[3:]
for t in targets:
    os.makedirs(os.path.join(dst, t))
for case in json.load(open(os.path.join(src, "cases.json"))):
    target = case["found"].split(":")[0].split()[-1]
    if target not in targets:
        sys.exit(f"fuzz: {case['file']}: found by unknown target '{target}'")
    shutil.copy(os.path.join(src, case["file"]), os.path.join(dst, target))
PY

export LSAN_OPTIONS="suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0"
mkdir -p "$build_dir/crashes" "$build_dir/logs"
printf '| target | seconds | executions | executions/s | crashes | UB reports: dama / system headers |\n'
printf '| --- | ---: | ---: | ---: | ---: | ---: |\n'
failed=0
for t in "${targets[@]}"; do
  if [ "$smoke" = 1 ]; then
    corpus="$build_dir/smoke-corpus/$t"  # fresh each time: the long runs' corpus is not read
    rm -rf "$corpus"
    budget=(-runs="${smoke_runs[$t]}" -seed=1)
  else
    corpus="$build_dir/corpus/$t"
    budget=(-max_total_time="$seconds")
  fi
  mkdir -p "$corpus"
  log="$build_dir/logs/$t.log"
  before=$(find "$build_dir/crashes" -name "$t-*" | wc -l)
  rc=0
  start=$SECONDS
  # shellcheck disable=SC2086  # target_flags holds several flags
  "$build_dir/fuzz/fuzz_$t" "${budget[@]}" -rss_limit_mb=2048 -malloc_limit_mb=1024 \
    ${target_flags[$t]:-} -timeout=10 -print_final_stats=1 -artifact_prefix="$build_dir/crashes/$t-" \
    "$corpus" "$seeds/$t" "$regressions/$t" > "$log" 2>&1 || rc=$?
  took=$((SECONDS - start))
  crashes=$(($(find "$build_dir/crashes" -name "$t-*" | wc -l) - before))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  # UndefinedBehaviorSanitizer reports and goes on: undefined behaviour in dama's code is a
  # finding; in a system header (stb) it is counted and left to its authors.
  ub_ours=$(grep 'runtime error:' "$log" | grep -vc '^/usr/include/' || true)
  ub_system=$(grep 'runtime error:' "$log" | grep -c '^/usr/include/' || true)
  printf '| %s | %s | %s | %s | %s | %s / %s |\n' "$t" "$took" "${execs:-0}" \
    "$(( ${execs:-0} / (took > 0 ? took : 1) ))" "$crashes" "$ub_ours" "$ub_system"
  if [ "$rc" -ne 0 ] || [ "$crashes" -gt 0 ] || [ "$ub_ours" -gt 0 ]; then
    failed=1
    echo "fuzz: $t failed (exit $rc); see $log" >&2
  fi
done
exit $failed

#!/usr/bin/env bash
# Installs dama's system dependencies (Debian packages) when missing, then configures and builds
# into build/. Idempotent: on a set-up machine it only runs an incremental build.
#   scripts/setup.sh            install + configure + build (Release)
#   DAMA_BUILD_DIR=dir scripts/setup.sh   build elsewhere
#   DAMA_SETUP_NO_BUILD=1 scripts/setup.sh   install only
#   DAMA_SETUP_EXTRA_PACKAGES="clang-14 ..." scripts/setup.sh   more Debian packages (scripts/fuzz.sh)
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(
  build-essential cmake pkg-config ccache
  libtorch-dev nlohmann-json3-dev libcli11-dev libstb-dev libjpeg62-turbo-dev libzip-dev zlib1g-dev
  libnanoflann-dev libassimp-dev libgtest-dev libgmock-dev libbenchmark-dev
  libcpp-httplib-dev chromium
  python3-numpy
  python3-dev python3-torch pybind11-dev python3-pytest
)
# Debian's CUDA builds of libtorch (contrib: libtorch-cuda-dev, python3-torch-cuda) conflict with
# the CPU ones and serve as well: where one is installed it is kept.
installed() { dpkg-query -W -f='${Status}' "$1" 2> /dev/null | grep -q "install ok installed"; }
for p in libtorch-dev python3-torch; do
  cuda="${p/torch/torch-cuda}"
  installed "$cuda" && packages=("${packages[@]/#$p/$cuda}")
done
# shellcheck disable=SC2206  # a space-separated list of package names
packages+=(${DAMA_SETUP_EXTRA_PACKAGES:-})
# Node.js for the viewer's packages (npm ci) and its browser test; Debian's unless one is there.
command -v npm > /dev/null || packages+=(nodejs npm)

missing=()
for p in "${packages[@]}"; do
  installed "$p" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The viewer's pinned npm packages (three, gaussian-splats-3d; puppeteer-core for its test),
# installed again only when package-lock.json changed.
if ! cmp -s viewer/package-lock.json viewer/node_modules/.dama-installed-lock 2> /dev/null; then
  echo "setup: installing the viewer's npm packages (npm ci in viewer/)"
  (cd viewer && npm ci --no-audit --no-fund --loglevel=error)
  cp viewer/package-lock.json viewer/node_modules/.dama-installed-lock
fi

[ "${DAMA_SETUP_NO_BUILD:-0}" = 1 ] && exit 0

build_dir="${DAMA_BUILD_DIR:-build}"
jobs="$(nproc)"
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release
fi
cmake --build "$build_dir" -j "$jobs"

# `import dama` for the system python3: a .pth file in its user site-packages naming the built
# package's folder (or set PYTHONPATH=build/python yourself).
if [ -f "$build_dir/python/dama/__init__.py" ]; then
  user_site="$(/usr/bin/python3 -m site --user-site)"
  mkdir -p "$user_site"
  echo "$(cd "$build_dir/python" && pwd)" > "$user_site/dama-build.pth"
  echo "setup: import dama works for /usr/bin/python3 ($user_site/dama-build.pth)"
fi

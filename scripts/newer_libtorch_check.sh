#!/usr/bin/env bash
# Builds dama against a newer libtorch than Debian 12's 1.13 and runs its test suite with it: the
# API, the C++ standard and (with DAMA_LIBTORCH=cuda) the CUDA build that a GPU machine's PyTorch
# brings, checked on a CPU machine. A Debian suite (unstable by default: libtorch 2.14 when
# written, which requires C++20) is installed into a chroot with debootstrap; a clone of this
# checkout's HEAD is set up there by scripts/setup.sh and tested with the README's test command.
# Needs root and deb.debian.org; about 2 GB of disk (7 GB with CUDA).
#   sudo scripts/newer_libtorch_check.sh [ROOT]   (default /tmp/dama-sid; kept for a rerun)
#   DAMA_DEBIAN_SUITE=trixie   another suite
#   DAMA_LIBTORCH=cuda   Debian's CUDA libtorch (contrib: libtorch-cuda-dev, python3-torch-cuda)
#                        with Debian's CUDA toolkit (non-free): dama's kernels, compiled by that
#                        nvcc, and libtorch_cuda linked in; without a GPU the CUDA tests skip.
#                        unstable's is uninstallable when written: DAMA_DEBIAN_SUITE=trixie.
# The summary is ROOT/root/newer_libtorch_check.txt; the logs lie beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
root="${1:-/tmp/dama-sid}"
suite="${DAMA_DEBIAN_SUITE:-sid}"
flavour="${DAMA_LIBTORCH:-cpu}"
case "$flavour" in
  cpu) components=main ;;
  cuda) components=main,contrib,non-free ;;
  *) echo "newer_libtorch_check: DAMA_LIBTORCH is cpu or cuda, not '$flavour'" >&2 && exit 2 ;;
esac

if [ ! -x "$root/usr/bin/apt-get" ]; then
  command -v debootstrap > /dev/null || apt-get install -y -qq debootstrap
  debootstrap --variant=minbase --components="$components" "$suite" "$root" http://deb.debian.org/debian
fi
echo "deb http://deb.debian.org/debian $suite ${components//,/ }" > "$root/etc/apt/sources.list"
# A mirror's unstable suite can be a snapshot whose Release file has expired.
echo 'Acquire::Check-Valid-Until "false";' > "$root/etc/apt/apt.conf.d/99dama-snapshot"
cp /etc/resolv.conf "$root/etc/resolv.conf"
# This machine's own certificate authorities (for npm behind a TLS proxy, say).
mkdir -p "$root/usr/local/share/ca-certificates"
cp -r /usr/local/share/ca-certificates/. "$root/usr/local/share/ca-certificates/" 2> /dev/null || true
mountpoint -q "$root/proc" || mount -t proc proc "$root/proc"
mountpoint -q "$root/dev" || mount --bind /dev "$root/dev"
trap 'umount "$root/dev" "$root/proc" 2> /dev/null || true' EXIT

rm -rf "$root/root/dama"
git clone -q "$(pwd)" "$root/root/dama"
# shellcheck disable=SC2016  # the script runs in the chroot, which expands it
chroot "$root" /usr/bin/env DAMA_LIBTORCH="$flavour" /bin/bash -c '
  set -uo pipefail
  cd /root/dama
  apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq git sudo ca-certificates > /dev/null
  update-ca-certificates > /dev/null
  if [ "$DAMA_LIBTORCH" = cuda ]; then
    # The nvidia-cudnn package of Debian is a script that downloads cuDNN from NVIDIA when it is
    # installed, which no machine here can reach. dama calls no cuDNN, and without a GPU libtorch
    # never does, but libtorch_cuda needs a libcudnn.so.9 to load (bound at load time): a
    # placeholder package stands in for the script, and a library of stubs that abort stands in
    # for cuDNN, with the symbols and the version that libtorch imports.
    mkdir -p /root/placeholder-cudnn/DEBIAN
    printf "%s\n" "Package: nvidia-cudnn" "Version: 9.0.0.312~placeholder" "Architecture: amd64" \
      "Maintainer: dama <dama@localhost>" "Description: placeholder for the cuDNN download script" \
      > /root/placeholder-cudnn/DEBIAN/control
    dpkg-deb --build /root/placeholder-cudnn /root/placeholder-cudnn.deb > /dev/null
    dpkg -i /root/placeholder-cudnn.deb > /dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends build-essential \
      nvidia-cuda-toolkit libtorch-cuda-dev python3-torch-cuda > /root/cuda-install.log 2>&1 ||
      { tail -30 /root/cuda-install.log; exit 2; }
    (
      set -e
      cd /root/placeholder-cudnn
      objdump -T /usr/lib/x86_64-linux-gnu/libtorch_cuda.so /usr/lib/x86_64-linux-gnu/libtorch_python.so |
        awk "/[(]libcudnn[.]so[.]9[)]/ {print \$NF}" | sort -u > symbols
      { echo "#include <stdlib.h>"; sed "s/.*/void &(void) { abort(); }/" symbols; } > stubs.c
      { echo "libcudnn.so.9 { global:"; sed "s/.*/  &;/" symbols; echo "local: *; };"; } > stubs.map
      gcc -shared -fPIC -Wl,-soname,libcudnn.so.9 -Wl,--version-script=stubs.map stubs.c \
        -o /usr/local/lib/libcudnn.so.9
      ldconfig
    ) || { echo "newer_libtorch_check: the cuDNN stubs failed"; exit 2; }
  fi
  scripts/setup.sh > /root/setup.log 2>&1
  setup=$?
  ctest --test-dir build --output-on-failure -j 2 --no-tests=error > /root/ctest.log 2>&1
  tests=$?
  {
    echo "commit: $(git rev-parse --short HEAD)"
    echo "suite: $(. /etc/os-release && echo "$PRETTY_NAME")"
    echo "libtorch: $(python3 -c "import torch; print(torch.__version__, \"CUDA\", torch.version.cuda)")"
    echo "compiler: $(c++ --version | head -1)"
    grep -m1 "C++2" /root/setup.log || echo "C++ standard: 17"
    if [ "$DAMA_LIBTORCH" = cuda ]; then
      echo "nvcc: $(nvcc --version | tail -1)"
      grep -m1 "CUDA rasterizer kernels built" /root/setup.log || echo "CUDA kernels: not built"
      echo "dama links: $(ldd build/apps/dama/dama | grep -oE "lib(torch_cuda|c10_cuda|cudart)[^ ]*" | sort -u | tr "\n" " ")"
      echo "dama reconstruct --device cuda: $(build/apps/dama/dama reconstruct --data /nowhere \
        --out /tmp/unused --device cuda 2>&1 | tail -1)"
    fi
    echo "scripts/setup.sh exit status: $setup"
    echo "ctest exit status: $tests"
    grep -E "tests passed|tests failed" /root/ctest.log || true
    sed -n "/The following tests FAILED/,\$p" /root/ctest.log
  } > /root/newer_libtorch_check.txt
  [ "$setup" = 0 ] && [ "$tests" = 0 ]
' && status=0 || status=$?
cat "$root/root/newer_libtorch_check.txt"
exit "$status"

#!/usr/bin/env bash
# Builds dama against a newer libtorch than Debian 12's 1.13 and runs its test suite with it: the
# API and the C++ standard that a GPU machine's PyTorch brings, checked on a CPU machine. Debian
# unstable (libtorch 2.14 when written, which requires C++20) is installed into a chroot with
# debootstrap; a clone of this checkout's HEAD is set up there by scripts/setup.sh and tested
# with the README's test command. Needs root and deb.debian.org; about 2 GB of disk.
#   sudo scripts/newer_libtorch_check.sh [ROOT]   (default /tmp/dama-sid; kept for a rerun)
# The summary is ROOT/root/newer_libtorch_check.txt; the logs lie beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
root="${1:-/tmp/dama-sid}"
suite="${DAMA_DEBIAN_SUITE:-sid}"

if [ ! -x "$root/usr/bin/apt-get" ]; then
  command -v debootstrap > /dev/null || apt-get install -y -qq debootstrap
  debootstrap --variant=minbase "$suite" "$root" http://deb.debian.org/debian
fi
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
chroot "$root" /bin/bash -c '
  set -uo pipefail
  cd /root/dama
  apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq git sudo ca-certificates > /dev/null
  update-ca-certificates > /dev/null
  scripts/setup.sh > /root/setup.log 2>&1
  setup=$?
  ctest --test-dir build --output-on-failure -j 2 --no-tests=error > /root/ctest.log 2>&1
  tests=$?
  {
    echo "commit: $(git rev-parse --short HEAD)"
    echo "libtorch: $(python3 -c "import torch; print(torch.__version__)")"
    echo "compiler: $(c++ --version | head -1)"
    grep -m1 "C++2" /root/setup.log || echo "C++ standard: 17"
    echo "scripts/setup.sh exit status: $setup"
    echo "ctest exit status: $tests"
    grep -E "tests passed|tests failed" /root/ctest.log || true
    sed -n "/The following tests FAILED/,\$p" /root/ctest.log
  } > /root/newer_libtorch_check.txt
  [ "$setup" = 0 ] && [ "$tests" = 0 ]
' && status=0 || status=$?
cat "$root/root/newer_libtorch_check.txt"
exit "$status"

#!/usr/bin/env bash
# Gathers the Debian libraries that dama builds against, but that a GPU machine's image lacks, into
# one prefix (default build-device-deps/, about 29 MB) for the `run` tool to carry there:
# headers, shared libraries with the non-system libraries they load, their CMake package files
# and pkg-config files (relocated to the prefix), pkgconf itself and GoogleTest.
# scripts/device_check.sh builds all of dama against it and a CUDA libtorch.
#   scripts/device_deps.sh [PREFIX]
set -euo pipefail
cd "$(dirname "$0")/.."
prefix="${1:-build-device-deps}"
arch=x86_64-linux-gnu
rm -rf "$prefix"
mkdir -p "$prefix/include" "$prefix/lib/$arch/pkgconfig" "$prefix/lib/$arch/cmake" \
  "$prefix/share/cmake" "$prefix/bin"

for header in assimp nlohmann CLI gtest gmock stb nanoflann.hpp httplib.h zip.h zipconf.h jpeglib.h \
  jmorecfg.h jerror.h zlib.h zconf.h; do
  cp -r "/usr/include/$header" "$prefix/include/"
done
cp "/usr/include/$arch/jconfig.h" "$prefix/include/"
# httplib.h, built with OpenSSL, zlib and brotli support, includes their headers.
cp -r /usr/include/openssl /usr/include/brotli "$prefix/include/"
cp "/usr/include/$arch/openssl/"*.h "$prefix/include/openssl/"
cp -r "/usr/lib/$arch/cmake/assimp-5.2" "/usr/lib/$arch/cmake/GTest" "$prefix/lib/$arch/cmake/"
cp -r /usr/share/cmake/CLI11 /usr/share/cmake/nlohmann_json "$prefix/share/cmake/"
# assimp's CMake package, made relocatable: it asks for draco's (whose files name /usr) and names
# /usr's libz.so, draco::draco and -lminizip for its users to link, which only a static libassimp
# needs (the shared one loads them itself, from the prefix below).
sed -i '/find_package(draco/d' "$prefix/lib/$arch/cmake/assimp-5.2/assimpConfig.cmake"
sed -i 's|^  INTERFACE_LINK_LIBRARIES .*$|  INTERFACE_LINK_LIBRARIES ""|' \
  "$prefix/lib/$arch/cmake/assimp-5.2/assimpTargets.cmake"
if grep -q "draco" "$prefix/lib/$arch/cmake/assimp-5.2/"*.cmake; then
  echo "device_deps: assimp's CMake package still names draco (another assimp version?)" >&2
  exit 1
fi
cp "/usr/lib/$arch/"lib{gtest,gtest_main,gmock,gmock_main}.a "$prefix/lib/$arch/"

# The libraries dama links, their link-time names, and what they load that is not glibc, the GCC
# runtime (on every machine that has a compiler).
direct=(libzip.so libjpeg.so libassimp.so libcpp-httplib.so libz.so)
system='^(libc|libm|libdl|libpthread|librt|libstdc\+\+|libgcc_s|ld-linux-x86-64)\.so'
declare -A seen=()
for lib in "${direct[@]}"; do
  real="$(readlink -f "/usr/lib/$arch/$lib")"
  cp -P "/usr/lib/$arch/$lib"* "$prefix/lib/$arch/"
  while read -r name path; do
    if [[ ! "$name" =~ $system ]] && [ -z "${seen[$name]:-}" ]; then
      seen[$name]=1
      cp -L "$path" "$prefix/lib/$arch/$name"
    fi
  done < <(ldd "$real" | awk '$3 ~ /^\// {print $1, $3}')
done

# pkg-config files at the prefix, without the private requirements (static linking only).
# shellcheck disable=SC2016  # ${pcfiledir} is for pkg-config
for pc in libzip cpp-httplib; do
  sed -e 's|^prefix=/usr$|prefix=${pcfiledir}/../../..|' -e '/^Requires.private:/d' \
    "/usr/lib/$arch/pkgconfig/$pc.pc" > "$prefix/lib/$arch/pkgconfig/$pc.pc"
done
# pkgconf with its library in libexec/, behind a wrapper that points the loader there for it alone:
# the prefix's libraries are never on the search path of the machine's own programs (a newer
# system's cmake, say, would load the prefix's older OpenSSL and stop).
mkdir -p "$prefix/libexec"
cp /usr/bin/pkgconf "$prefix/libexec/"
cp -L "$(ldd /usr/bin/pkgconf | awk '/libpkgconf/ {print $3}')" "$prefix/libexec/"
cat > "$prefix/bin/pkgconf" << 'EOF_WRAPPER'
#!/bin/sh
libexec="$(dirname "$(readlink -f "$0")")/../libexec"
LD_LIBRARY_PATH="$libexec${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" exec "$libexec/pkgconf" "$@"
EOF_WRAPPER
chmod +x "$prefix/bin/pkgconf"
ln -sf pkgconf "$prefix/bin/pkg-config"
du -sh "$prefix"

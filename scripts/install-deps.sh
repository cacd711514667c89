#!/usr/bin/env bash
# Installs the Debian packages tempdata builds and tests against, only if some are missing.
#   libmujoco-dev  MuJoCo 2.2.2 headers + library (simulation)
#   libclang-dev   needed by bindgen to read the MuJoCo headers
#   cmake >= 3.26  builds HDF5 2.2 from source (D4RL dataset files; linked statically): bookworm
#                  has 3.25, so it comes from bookworm-backports
#   hdf5-tools     h5dump (Debian's HDF5 1.10), used by the tests to check that our files read
#                  with an independent, older reader
#   libosmesa6-dev off-screen OpenGL (software) for rendering frames, videos and pixel observations
#   fonts-dejavu-core  the TrueType font figures (heatmaps, learning curves) are lettered with
#   g++            builds the bundled OpenH264 encoder (MP4 videos)
set -euo pipefail
packages=(libmujoco-dev libclang-dev hdf5-tools pkg-config libosmesa6-dev fonts-dejavu-core g++)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# CMake 3.26 or newer (HDF5 2.2's build requires it).
cmake_ok() {
  command -v cmake >/dev/null || return 1
  local v
  v=$(cmake --version | sed -n '1s/[^0-9]*\([0-9]*\)\.\([0-9]*\).*/\1 \2/p')
  set -- $v
  [ "${1:-0}" -gt 3 ] || { [ "${1:-0}" -eq 3 ] && [ "${2:-0}" -ge 26 ]; }
}
if [ ${#missing[@]} -eq 0 ] && cmake_ok; then
  echo "system packages: all present (${packages[*]} cmake)"
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
if ! cmake_ok; then
  echo "installing cmake from bookworm-backports (bookworm's 3.25 is too old for HDF5 2.2)"
  echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports cmake
fi
cmake_ok || { echo "cmake 3.26 or newer is required (found: $(cmake --version 2>/dev/null | head -1))" >&2; exit 1; }

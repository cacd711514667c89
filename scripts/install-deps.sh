#!/usr/bin/env bash
# Installs the Debian packages tempdata builds and tests against, only if some are missing.
#   libmujoco-dev  MuJoCo 2.2.2 headers + library (simulation)
#   libclang-dev   needed by bindgen to read the MuJoCo headers
#   libhdf5-dev    HDF5 1.10 (D4RL dataset files), pkg-config finds it
#   hdf5-tools     h5dump, used by the tests to check our files with an independent reader
#   libosmesa6-dev off-screen OpenGL (software) for rendering frames, videos and pixel observations
#   fonts-dejavu-core  the TrueType font figures (heatmaps, learning curves) are lettered with
#   g++            builds the bundled OpenH264 encoder (MP4 videos)
set -euo pipefail
packages=(libmujoco-dev libclang-dev libhdf5-dev hdf5-tools pkg-config libosmesa6-dev fonts-dejavu-core g++)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "system packages: all present (${packages[*]})"
  exit 0
fi
echo "installing: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"

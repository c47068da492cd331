#!/usr/bin/env bash
# Idempotent set-up: installs the Debian 12 packages Regolith needs, only when some are missing.
# Works as root; otherwise prints the sudo command to run. Safe to run any number of times.
set -euo pipefail

PACKAGES=(
  # build
  cmake g++ ninja-build pkg-config zlib1g-dev libx11-dev
  # core libraries
  libglm-dev libhwy-dev libtbb-dev libgeographiclib-dev libtomlplusplus-dev libcli11-dev
  # Vulkan, shaders, window (engine and tools)
  libglfw3-dev libimgui-dev mesa-vulkan-drivers libvulkan-dev vulkan-tools vulkan-validationlayers
  glslang-tools glslang-dev spirv-tools
  # images, volumes, stores
  libopenimageio-dev openimageio-tools libopenvdb-dev libboost-iostreams-dev
  libsqlite3-dev sqlite3 libzstd-dev
  # distributed bakes (worldgen bake --mpi)
  openmpi-bin libopenmpi-dev
  # spherical-harmonic shapes: NIfTI coefficient volumes; DIPY's shipped ODFs (the glyph world and
  # the SH oracle read its data files in place)
  libnifti2-dev python3-dipy
  # tests and benchmarks
  libgtest-dev libbenchmark-dev strace
  # the Python module and its tests
  python3-dev python3-numpy pybind11-dev python3-pytest
  # fuzz targets (libFuzzer comes with clang)
  clang libclang-rt-14-dev
  # headless display for window tests and screenshots; plots for `worldgen report`
  xvfb xauth x11-apps imagemagick gnuplot-nox
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  exit 0
fi

cmd="apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    sudo sh -c "$cmd"
  else
    echo "setup: missing packages: ${missing[*]}" >&2
    echo "setup: run as root:  sudo sh -c '$cmd'" >&2
    exit 1
  fi
else
  echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
  sh -c "$cmd"
fi

#!/usr/bin/env bash
# Configure and build the release tree (build/, executables in build/bin/). Extra arguments go to
# the CMake configure step, e.g. scripts/build.sh -DREGOLITH_WITH_OPENVDB=OFF.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset release "$@" >/dev/null
cmake --build --preset release -j "$(nproc)"

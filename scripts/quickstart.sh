#!/usr/bin/env bash
# Quick start: install what is needed, build, and run the main job on the embedded default world.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
./build/bin/worldgen sample --level 6

#!/usr/bin/env bash
# Quick start: install what is needed, build, and run the main job on the embedded default world.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
mkdir -p out
./build/bin/worldgen info
./build/bin/worldgen render --stats -o out/default.png
echo "open out/default.png to see it"

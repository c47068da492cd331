#!/usr/bin/env bash
# Install what is needed, build, and run every test tier: unit (and, as they land, stability and
# gpu) in the release build; the installed package from an outside project; the unit tier built
# without OpenVDB; and the unit tier under ASan + UBSan. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh

# Vulkan/X programs want a private runtime directory (XDG_RUNTIME_DIR).
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d /tmp/regolith-xdg.XXXXXX)}"
chmod 700 "$XDG_RUNTIME_DIR"
jobs="$(nproc)"

echo "== release: all tiers (the GPU tier on lavapipe, under a virtual X server for the window test)"
xvfb-run -a -s "-screen 0 1280x720x24" ctest --preset release -j "$jobs" --timeout 600

echo "== consumer: an outside project against the installed package"
rm -rf build/install build/consumer
cmake --install build --prefix "$PWD/build/install" >/dev/null
cmake -S tests/consumer -B build/consumer -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build/install" >/dev/null
cmake --build build/consumer
./build/consumer/consumer
./build/consumer/consumer_engine
echo "== consumer: the terrain component alone, with Vulkan made unfindable"
rm -rf build/consumer-terrain
cmake -S tests/consumer -B build/consumer-terrain -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build/install" \
  -DCONSUMER_TERRAIN_ONLY=ON -DCMAKE_DISABLE_FIND_PACKAGE_Vulkan=ON >/dev/null
cmake --build build/consumer-terrain
./build/consumer-terrain/consumer

echo "== without OpenVDB: unit tier"
cmake --preset novdb >/dev/null
cmake --build --preset novdb -j "$jobs"
ctest --preset novdb -j "$jobs" --timeout 600

echo "== asan-ubsan: unit tier"
cmake --preset asan-ubsan >/dev/null
cmake --build --preset asan-ubsan -j "$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --preset asan-ubsan -j "$jobs" --timeout 1200

echo "== fuzz: the world parser and the tile decoder (clang libFuzzer, ASan + UBSan), fixed runs"
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz -j "$jobs"
ctest --preset fuzz --timeout 600
echo "== all tiers passed"

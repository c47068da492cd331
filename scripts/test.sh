#!/usr/bin/env bash
# Install what is needed, build, and run every test tier: unit, stability and gpu (release build),
# then the unit tier once more under ASan + UBSan. Exits non-zero on the first failing tier.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh

# Vulkan/X programs want a private runtime directory (TOOLCHAIN.md section 5).
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d /tmp/regolith-xdg.XXXXXX)}"
chmod 700 "$XDG_RUNTIME_DIR"

echo "== release: all tiers"
ctest --preset release -j "$(nproc)" --timeout 600

echo "== asan-ubsan: unit tier"
cmake --preset asan-ubsan >/dev/null
cmake --build --preset asan-ubsan -j "$(nproc)"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --preset asan-ubsan -j "$(nproc)" --timeout 900
echo "== all tiers passed"

#!/usr/bin/env bash
# The installed package stands on its own: install the build tree, move the prefix, hide the
# source and build trees, then run the installed tools from the moved copy: `worldgen info` on a
# shipped world and on the default, a reference render (the engine's run-time shader compile),
# `report --quick`, a query and `flythrough --help`. The trees are hidden by mounting empty
# folders over them in a private mount namespace (unshare); where user namespaces are not
# allowed, the same commands run under strace instead and fail if any opened path lies in either
# tree.
# Usage: test_installed_copy.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$(cd "$1" && pwd)
SRC=$(cd "$2" && pwd)
T=$(mktemp -d "${TMPDIR:-/tmp}/regolith_installed.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

cmake --install "$BUILD" --prefix "$T/first" >/dev/null
mv "$T/first" "$T/moved"
P="$T/moved"
[ -x "$P/bin/worldgen" ] || fail "worldgen is not installed"
[ -x "$P/bin/flythrough" ] || echo "note: flythrough is not part of this build (no libimgui-dev)"

cat > "$T/steps.sh" <<STEPS
set -euo pipefail
cd "$T"
"$P/bin/worldgen" info earth > info_earth.txt
"$P/bin/worldgen" info > info_default.txt
"$P/bin/worldgen" query earth --lat 27.988 --lon 86.925 --json > query.json
if [ -n "\$(ls "$P"/lib/libregolith_engine.so* 2>/dev/null)" ]; then
  "$P/bin/worldgen" render --method reference --size 64x36 -o ref.png > render.txt
  "$P/bin/worldgen" report --quick default -o report > report.txt 2>&1
fi
if [ -x "$P/bin/flythrough" ]; then "$P/bin/flythrough" --help > fly_help.txt; fi
if [ -d "$P/lib/python3/dist-packages" ]; then
  PYTHONPATH="$P/lib/python3/dist-packages" /usr/bin/python3 -c "import regolith; w = regolith.load_world('earth'); \
b = regolith.Body(w); print(w.description['body'], float(b.surface(27.988, 86.925)['height']))" > python.txt
  if [ -f "$P/share/regolith/examples/landing_dataset.py" ] && [ -n "\$(ls "$P"/lib/libregolith_engine.so* 2>/dev/null)" ]; then
    PYTHONPATH="$P/lib/python3/dist-packages" /usr/bin/python3 "$P/share/regolith/examples/landing_dataset.py" \
      --out landing --frames 2 --size 64x36 > landing.txt
  fi
fi
STEPS

if unshare -rm true 2>/dev/null; then
  mode="source and build trees hidden (unshare)"
  # The build tree may lie inside the source tree: hide it first, then the source tree.
  unshare -rm bash -c "mount -t tmpfs none '$BUILD' && mount -t tmpfs none '$SRC' && \
    [ -z \"\$(ls -A '$SRC')\" ] && bash '$T/steps.sh'" || fail "a step failed with the trees hidden"
elif command -v strace >/dev/null && strace -f -qq -e trace=%file -o /dev/null true 2>/dev/null; then
  mode="opened paths traced (strace)"
  # From the temporary folder, with no old working directory for bash to check.
  (cd "$T" && unset OLDPWD && strace -f -qq -e trace=%file -o "$T/trace.txt" bash "$T/steps.sh") ||
    fail "a step failed"
  if grep -E "\"($SRC|$BUILD)[/\"]" "$T/trace.txt" | grep -v "^[0-9]* *execve" | head -5 | grep .; then
    fail "the installed copy touched the source or build tree (above)"
  fi
else
  # Neither user namespaces nor ptrace (a locked-down container): the steps run as they are, and
  # the binaries are checked to name neither tree, which is what would let them reach it.
  mode="source and build trees in place (no unshare or strace here; binaries checked for their paths)"
  for f in "$P"/bin/* "$P"/lib/libregolith_*; do
    if grep -a -q -e "$SRC/" -e "$BUILD/" "$f"; then fail "$f names the source or build tree"; fi
  done
  (cd "$T" && bash "$T/steps.sh") || fail "a step failed"
fi

grep -q "^world: Earth-like" "$T/info_earth.txt" || fail "info earth: $(head -2 "$T/info_earth.txt")"
grep -q "$P/share/regolith/worlds/earth.toml" "$T/info_earth.txt" || fail "earth.toml not read from the moved prefix"
grep -q "<embedded>/default.toml" "$T/info_default.txt" || fail "the default world is not the embedded one"
grep -q '"height"' "$T/query.json" || fail "query printed no height"
if [ -f "$T/python.txt" ]; then
  grep -q "^planet " "$T/python.txt" || fail "the installed Python module: $(cat "$T/python.txt")"
  echo "python module from the moved copy: $(cat "$T/python.txt")"
fi
if [ -f "$T/landing.txt" ]; then
  [ -s "$T/landing/poses.json" ] && [ -s "$T/landing/rgb/000001.png" ] && [ -s "$T/landing/depth/000001.exr" ] ||
    fail "the installed landing_dataset example: $(tail -2 "$T/landing.txt")"
  echo "installed landing_dataset example: $(tail -1 "$T/landing.txt")"
fi
if [ -f "$T/render.txt" ]; then
  [ -s "$T/ref.png" ] || fail "the reference render wrote no image"
  grep -q "method reference" "$T/render.txt" || fail "render: $(cat "$T/render.txt")"
  [ -s "$T/report/results.csv" ] && [ -s "$T/report/report.md" ] || fail "report --quick: $(tail -3 "$T/report.txt")"
  rows=$(($(wc -l < "$T/report/results.csv") - 1))
  [ "$rows" -gt 10 ] || fail "report --quick wrote $rows rows"
  echo "reference render and report --quick ($rows rows) from the moved copy"
fi
echo "PASS: the installed copy moved to $P runs with the $mode"

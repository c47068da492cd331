#!/usr/bin/env bash
# Regenerates docs/report/ (the committed error-against-run-time report for the shipped worlds).
# Set-up and build as the quick start does; then the default report set. Takes tens of minutes on
# lavapipe; pass extra worldgen report options after the script name (e.g. --quick).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d /tmp/regolith-xdg.XXXXXX)}"
chmod 700 "$XDG_RUNTIME_DIR"
rm -rf docs/report.new
./build/bin/worldgen report default rubble moon mars earth bilobe -o docs/report.new "$@"
# The paper's own scene: the SH glyph at N = 6 .. 64 (Figs. 1, 2 and 5), in its own folder.
./build/bin/worldgen report glyph --views orbit,specular --N 6,8,10,12,16,24,32,48,64 --size 480x270 \
  -o docs/report.new/glyph "$@"
# Per-comparison images (WORLD_VIEW_N<digits>_METHOD.png) stay out; the plots stay in.
# Keep one comparison per world (mid view, N = 32: reference, bilinear, Hermite).
for f in docs/report.new/*_N[0-9]*_*.png docs/report.new/glyph/*_N[0-9]*_*.png; do
  case "$f" in *_mid_N32_bilinear.png|*_mid_N32_hermite.png) ;; *) rm -f "$f" ;; esac
done
find docs/report.new -name "*_reference.png" ! -name "*_mid_reference.png" -delete
find docs/report.new/glyph -name "*_reference.png" -delete
rm -f docs/report.new/*.dat docs/report.new/gnuplot.log docs/report.new/plots.gp
rm -f docs/report.new/glyph/*.dat docs/report.new/glyph/gnuplot.log docs/report.new/glyph/plots.gp
# The hand-written guide to the report stays (refresh its figures when they change).
if [ -f docs/report/README.md ]; then cp docs/report/README.md docs/report.new/README.md; fi
rm -rf docs/report && mv docs/report.new docs/report
echo "docs/report regenerated"

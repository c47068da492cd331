#!/usr/bin/env bash
# The gallery (docs/gallery/): every shipped world from orbit, from 10 km and from 100 m above
# the ground (a fraction of that for the small bodies), at a low sun, with the full look.
# Needs a build (bash scripts/build.sh). SIZE=WxH to change the image size (default 640x360);
# WORLDS="earth mars" to redraw only those worlds.
set -euo pipefail
cd "$(dirname "$0")/.."
W=./build/bin/worldgen
OUT=docs/gallery
SIZE=${SIZE:-640x360}
mkdir -p "$OUT"
# world lat lon heading sun-azimuth sun-elevation orbit-altitude mid-altitude near-altitude
# orbit-pitch mid-pitch near-pitch (altitudes above the ground there; small bodies get heights in
# proportion to their size, and look more steeply down: the bilobe's surface falls away 23
# degrees below the horizontal 30 m above it)
shots=(
  "earth 37.0 25.5 300 250 10 2.0e6 1.0e4 100 -50 -15 -6"
  "mars -14.0 -59.0 45 120 15 1.5e6 1.0e4 100 -50 -15 -6"
  "moon 0.0 90.0 0 90 8 1.5e6 1.0e4 100 -50 -15 -6"
  "default 10.0 20.0 30 110 12 1.0e6 1.0e4 100 -50 -15 -6"
  "rubble 20.0 0.0 0 90 15 750 150 10 -90 -45 -6"
  "bilobe 0.0 0.0 0 90 25 3000 600 30 -90 -90 -35"
)
for s in "${shots[@]}"; do
  read -r name lat lon heading saz sel orbit mid near orbitPitch midPitch nearPitch <<<"$s"
  if [[ -n ${WORLDS:-} && " $WORLDS " != *" $name "* ]]; then continue; fi
  if [[ $name == bilobe ]] && ! $W info bilobe >/dev/null 2>&1; then
    echo "gallery: skipping bilobe (this build has no OpenVDB)"
    continue
  fi
  ground=$($W query "$name" --lat "$lat" --lon "$lon" --reference | awk '/^geodetic height/ {print $7}')
  for view in orbit mid near; do
    case $view in
      orbit) alt=$orbit; pitch=$orbitPitch ;;
      mid) alt=$mid; pitch=$midPitch ;;
      near) alt=$near; pitch=$nearPitch ;;
    esac
    camAlt=$(awk -v g="$ground" -v a="$alt" 'BEGIN { printf "%.3f", (g > 0 ? g : 0) + a }')
    $W render "$name" --camera "$lat,$lon,$camAlt,$heading,$pitch" --sun "$saz,$sel" --size "$SIZE" \
      --frames 1 --antialias -o "$OUT/${name}_${view}.png" | grep -E "^(rendered|frame)" | tr '\n' ' '
    echo
  done
done
echo "gallery: images in $OUT"

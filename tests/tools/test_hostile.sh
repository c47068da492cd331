#!/usr/bin/env bash
# Hostile input, one case per class of bad behaviour (docs/bake.md, "Bad input"): every case must
# end with exit code 2 (3 for a render that could not draw every tile) and exactly one
# "worldgen: error:" line naming the problem, and must leave the files it was given as they were.
# Usage: test_hostile.sh WORLDGEN
set -uo pipefail
WG=$1
T=$(mktemp -d "${TMPDIR:-/tmp}/regolith_hostile.XXXXXX")
trap 'rm -rf "$T"' EXIT
cd "$T"
failures=0
cases=0
# expect RC PATTERN -- CMD...: runs CMD, checks the exit code, one error line, and the pattern.
expect() {
  local want=$1 pat=$2; shift 3
  cases=$((cases + 1))
  "$@" > out.txt 2> err.txt
  local rc=$?
  local lines; lines=$(grep -c "error:" err.txt)
  if [ "$rc" != "$want" ] || [ "$lines" != 1 ] || ! grep -q -- "$pat" err.txt; then
    echo "FAIL: $* -> rc $rc (want $want), $lines error lines, want /$pat/:"; sed 's/^/    /' err.txt | head -5
    failures=$((failures + 1))
  else
    echo "ok   [$rc] $*: $(grep error: err.txt | cut -c1-150)"
  fi
}
have_render() { "$WG" render --help > /dev/null 2>&1; }

cat > w.toml <<'TOML'
name = "hostile"
body = "moon"
[shape]
type = "sphere"
radius = 2.0e5
[[layers]]
type = "fbm"
octaves = 4
wavelength = 4.0e4
amplitude = 800.0
[tiles]
N = 9
max_level = 6
TOML
sed 's/amplitude = 800.0/amplitude = 700.0/' w.toml > other.toml

echo "-- lenient parsing: values are read whole, and CLI11's own errors exit 2"
expect 2 "^worldgen: error: --lat" -- "$WG" query w.toml --lat 10abc --lon 2
if have_render; then
  expect 2 "'10abc' is not a finite number" -- "$WG" render w.toml --camera 10abc,0,100 -o x.png
  expect 2 "expects WxH" -- "$WG" render w.toml --size 10x10x10 -o x.png
  expect 2 "is out of range" -- "$WG" render w.toml --size 0x10 -o x.png
fi
expect 2 "not in range" -- "$WG" query w.toml --lat 100 --lon 0
expect 2 "voxel must be a positive" -- "$WG" export w.toml --what vdb --voxel nan -o x.vdb
expect 2 "voxel must be a positive" -- "$WG" export w.toml --what vdb --voxel -1 -o x.vdb

echo "-- work before the checks: every request is sized first"
expect 2 "not a regular file" -- "$WG" info /dev/zero
expect 2 "more than" -- "$WG" export w.toml --what heightmap --size 65536x32768 -o x.exr
expect 2 "mesh: level 9 with 257 vertices" -- "$WG" export w.toml --what mesh --level 9 --mesh-n 257 -o x.obj
if have_render; then
  expect 2 "tiles (.*MiB), more than --max-tiles" -- "$WG" render w.toml --level 8 -o x.png
fi

echo "-- unclear errors: folders, and the store that is at fault"
mkdir dir.toml
expect 2 "is a folder, not a world file" -- "$WG" info dir.toml
printf '[shape]\ntype = "mesh"\nfile = "dir.toml"\n' > meshdir.toml
expect 2 "is a folder, not a mesh file" -- "$WG" info meshdir.toml

echo "-- worlds that validate but cannot be used"
printf '[shape]\ntype = "sphere"\nradius = 1000.0\n[[layers]]\ntype = "fbm"\nwavelength = 500.0\namplitude = 1.0e300\n' > huge.toml
expect 2 "more than 10 times the body's radius" -- "$WG" info huge.toml

echo "-- stores: foreign files untouched, rows tied to their store, damage reported"
"$WG" bake w.toml --max-level 2 -o s.db --quiet > /dev/null || { echo "FAIL: bake"; exit 1; }
"$WG" bake other.toml --max-level 2 -o o.db --quiet > /dev/null || { echo "FAIL: bake"; exit 1; }
if command -v sqlite3 > /dev/null; then
  sqlite3 foreign.db "PRAGMA journal_mode = WAL; CREATE TABLE t (x); INSERT INTO t VALUES (1);" > /dev/null
  cp foreign.db foreign.orig
  expect 2 "not a Regolith tile store" -- "$WG" bake w.toml --max-level 1 -o foreign.db --quiet
  cmp -s foreign.db foreign.orig && [ "$(sqlite3 foreign.db 'PRAGMA journal_mode;')" = wal ] ||
    { echo "FAIL: the foreign database was changed"; failures=$((failures + 1)); }
  # A row spliced in from another world's store (same key, its own valid checksum) is refused.
  cp s.db spliced.db
  KEY=$(sqlite3 s.db "SELECT key FROM tiles WHERE level = 2 ORDER BY key LIMIT 1;")
  sqlite3 spliced.db "ATTACH 'o.db' AS o; UPDATE tiles SET data = (SELECT data FROM o.tiles WHERE key = $KEY),
    checksum = (SELECT checksum FROM o.tiles WHERE key = $KEY) WHERE key = $KEY;"
  cases=$((cases + 1))
  if "$WG" verify spliced.db --world w.toml > v.txt 2>&1 || ! grep -q "1 corrupted" v.txt; then
    echo "FAIL: a row spliced from another store passed verify:"; tail -3 v.txt; failures=$((failures + 1))
  else
    echo "ok   [1] verify spliced.db: $(grep CORRUPT v.txt | cut -c1-120)"
  fi
  # A crafted row claiming an 8 GB tile is refused before anything is allocated.
  cp s.db crafted.db
  sqlite3 crafted.db "UPDATE tiles SET raw_size = 8000000000, data = X'28B52FFD00000000' WHERE key = $KEY;"
  cases=$((cases + 1))
  if (ulimit -v 4000000; "$WG" verify crafted.db > v.txt 2>&1) || ! grep -q "not the store's tile size" v.txt; then
    echo "FAIL: the crafted row:"; tail -3 v.txt; failures=$((failures + 1))
  else
    echo "ok   [1] verify crafted.db: $(grep CORRUPT v.txt | cut -c1-120)"
  fi
  # Odd metadata: an error naming the key, not a crash.
  cp s.db meta.db
  sqlite3 meta.db "UPDATE meta SET value = '-7' WHERE key = 'N';"
  expect 2 "metadata 'N' is '-7'" -- "$WG" verify meta.db
  # A corrupt merge input is blamed, not the output.
  cp o.db bad_in.db
  sqlite3 bad_in.db "UPDATE tiles SET checksum = checksum + 1 WHERE key = $KEY;"
  expect 2 "bad_in.db: tile" -- "$WG" merge merged.db bad_in.db
  # A merge that leaves levels short warns.
  "$WG" bake w.toml --max-level 2 --shard 0/2 -o half.db --quiet > /dev/null
  "$WG" merge m2.db half.db > /dev/null 2> merge.err
  cases=$((cases + 1))
  if grep -q "incomplete; was a shard left out" merge.err; then echo "ok   merge of one shard of two warns"
  else echo "FAIL: merge of half the shards did not warn"; failures=$((failures + 1)); fi
  # A streamed render from a store with a damaged tile draws its parent, says so and fails.
  if have_render; then
    cp s.db damaged.db
    sqlite3 damaged.db "UPDATE tiles SET checksum = checksum + 1 WHERE level = 2;"
    expect 3 "could not be produced" -- "$WG" render w.toml --store damaged.db --size 64x36 --look plain \
      --camera 0,0,20000,0,-60 -o d.png
  fi
fi

echo "-- success reported when data was lost: a write past the file-size limit fails, and leaves nothing"
cases=$((cases + 1))
(ulimit -f 8; "$WG" make-shape -o shape.obj > out.txt 2> err.txt); rc=$?
if [ $rc != 2 ] || [ "$(grep -c error: err.txt)" != 1 ] || ! grep -q "^worldgen: error: shape.obj: write failed" err.txt || ls -A | grep -q "shape"; then
  echo "FAIL: make-shape over the file-size limit: rc $rc"; cat err.txt; ls; failures=$((failures + 1))
else
  echo "ok   [2] make-shape under ulimit -f 8: $(grep error: err.txt | cut -c1-120)"
fi
cases=$((cases + 1))
(ulimit -f 8; "$WG" export w.toml --what heightmap --size 512x256 -o hm.png > out.txt 2> err.txt); rc=$?
if [ $rc != 2 ] || [ "$(grep -c error: err.txt)" != 1 ] || ! grep -q "write failed" err.txt || ls -A | grep -q "hm"; then
  echo "FAIL: heightmap PNG over the file-size limit: rc $rc"; cat err.txt; ls; failures=$((failures + 1))
else
  echo "ok   [2] export heightmap PNG under ulimit -f 8: $(grep error: err.txt | cut -c1-120)"
fi
cases=$((cases + 1))
(ulimit -f 8; "$WG" bake w.toml --max-level 4 -o big.db --quiet > out.txt 2> err.txt); rc=$?
if [ $rc != 2 ] || [ "$(grep -c error: err.txt)" != 1 ]; then
  echo "FAIL: bake over the file-size limit: rc $rc"; cat err.txt; failures=$((failures + 1))
else
  echo "ok   [2] bake under ulimit -f 8: $(grep error: err.txt | cut -c1-120)"
fi

echo "$((cases - failures)) of $cases hostile cases behave"
[ $failures = 0 ]

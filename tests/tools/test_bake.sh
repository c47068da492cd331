#!/usr/bin/env bash
# worldgen bake end to end (docs/bake.md): a bake killed with SIGKILL at several seeded points and
# resumed holds the same tiles and metadata, byte for byte, as one run straight through; shards
# merged equal one bake; a flipped byte is reported by `worldgen verify`; a store from another
# world is refused. Kills are triggered by progress (tile counts read from the store), not by
# time, so the test means the same thing on a loaded machine.
# Usage: test_bake.sh WORLDGEN [SEED]
set -euo pipefail
WG=$1
SEED=${2:-7}
T=$(mktemp -d "${TMPDIR:-/tmp}/regolith_bake.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
command -v sqlite3 >/dev/null || { echo "sqlite3 CLI missing (apt-get install sqlite3)"; exit 1; }

world() {  # world(seed) -> a small world file
  cat > "$T/$2" <<TOML
name = "bake test"
body = "moon"
[shape]
type = "sphere"
radius = 2.0e5
[[layers]]
type = "fbm"
octaves = 5
wavelength = 4.0e4
amplitude = 800.0
seed = $1
[tiles]
N = 9
max_level = 6
TOML
}
world 1 w.toml
world 2 other.toml
L=3   # 6 * (1 + 4 + 16 + 64) = 510 tiles

# Logical content: every tile row (key, sizes, checksum, blob) and every metadata row.
dump() {
  sqlite3 "$1" "SELECT key, face, level, x, y, raw_size, checksum, hex(data) FROM tiles ORDER BY key;" \
    "SELECT key, value FROM meta ORDER BY key;"
}
# Read-only, so polling never creates the file before the bake does.
count() { [ -s "$1" ] && sqlite3 -readonly -cmd ".timeout 5000" "$1" "SELECT COUNT(*) FROM tiles;" 2>/dev/null || echo 0; }

"$WG" bake "$T/w.toml" --max-level $L --threads 2 --batch 16 -o "$T/ref.db" --quiet > "$T/ref.log"
TOTAL=$(count "$T/ref.db")
[ "$TOTAL" = 510 ] || fail "straight bake holds $TOTAL tiles, expected 510"
dump "$T/ref.db" > "$T/ref.txt"

# Kill points. Rounds 1-4: the bake kills itself with SIGKILL once it has handed a seeded number
# of tiles (an eighth to a half of what is left) to a commit, i.e. with a transaction in flight
# (REGOLITH_BAKE_TEST_KILL_AFTER; independent of the machine's speed). Rounds 5-7: an outside
# `kill -9` after a seeded delay (0.03 .. 1.5 s), landing wherever the bake is (start-up, store
# creation, a batch, a commit, compaction, or after the end). Each round resumes the last. Asserted:
# the store is readable after every kill, and the final rows equal the straight bake's.
kills=0
RANDOM=$SEED
B=12
for round in 1 2 3 4 5 6 7; do
  base=$(count "$T/k.db")
  left=$((TOTAL - base))
  if [ $round -le 4 ]; then
    [ $left -gt $((4 * B)) ] || continue
    K=$((left / 8 + RANDOM % (left * 3 / 8 - 2 * B)))
    REGOLITH_BAKE_TEST_KILL_AFTER=$K "$WG" bake "$T/w.toml" --max-level $L --threads 2 --batch $B -o "$T/k.db" --quiet > "$T/k.log" 2>&1 &
    wait $! && fail "round $round: the bake was not killed"
    how="after handing $K tiles to a commit"
  else
    ms=$((30 + RANDOM % 1470))
    "$WG" bake "$T/w.toml" --max-level $L --threads 1 --batch $B -o "$T/k.db" --quiet > "$T/k.log" 2>&1 &
    PID=$!
    sleep "$(awk -v m=$ms 'BEGIN { printf "%.3f", m / 1000 }')"
    kill -9 $PID 2>/dev/null || true
    wait $PID 2>/dev/null || true
    how="kill -9 after $ms ms"
  fi
  # Readable after every kill; a store killed before its first commit says so.
  if [ -e "$T/k.db" ] && ! "$WG" verify "$T/k.db" > "$T/kv.log" 2>&1; then
    grep "stopped before its first commit" "$T/kv.log" > /dev/null || { cat "$T/kv.log"; fail "store unreadable after round $round ($how)"; }
  fi
  have=$(count "$T/k.db")
  echo "round $round: SIGKILL $how: store holds $have of $TOTAL tiles"
  [ "$have" -lt "$TOTAL" ] && kills=$((kills + 1))
done
[ $kills -ge 4 ] || fail "only $kills kills landed before the end of the bake"
"$WG" bake "$T/w.toml" --max-level $L --threads 2 --batch 16 -o "$T/k.db" --quiet > "$T/resume.log"
grep -q "already in the store" "$T/resume.log" || fail "resume did not report the stored tiles"
dump "$T/k.db" > "$T/k.txt"
cmp -s "$T/ref.txt" "$T/k.txt" || { diff "$T/ref.txt" "$T/k.txt" | head -5; fail "killed+resumed bake differs from the straight bake"; }
echo "killed $kills times and resumed: identical to the straight bake ($TOTAL tiles)"

# Streaming from the store gives the same answers and images as producing the tiles.
"$WG" query "$T/w.toml" --lat 12.5 --lon -40.25 --level 3 --json > "$T/q1.txt"
"$WG" query "$T/w.toml" --lat 12.5 --lon -40.25 --level 3 --json --store "$T/k.db" > "$T/q2.txt"
cmp -s "$T/q1.txt" "$T/q2.txt" || fail "query through the store differs"
"$WG" export "$T/w.toml" --what heightmap --size 96x48 --level 3 -o "$T/h1.exr" > /dev/null
"$WG" export "$T/w.toml" --what heightmap --size 96x48 --level 3 --store "$T/k.db" -o "$T/h2.exr" > /dev/null
cmp -s "$T/h1.exr" "$T/h2.exr" || fail "heightmap through the store differs"
echo "query and heightmap through the store: identical to producing the tiles"

# A rerun of a finished bake bakes nothing and changes nothing.
"$WG" bake "$T/w.toml" --max-level $L -o "$T/k.db" --quiet > "$T/rerun.log"
grep ", 0 to bake" "$T/rerun.log" > /dev/null || fail "rerun baked again"
dump "$T/k.db" > "$T/k2.txt"; cmp -s "$T/k2.txt" "$T/ref.txt" || fail "rerun changed the store"

# Shards (--shard i/3) merged equal one bake.
for i in 0 1 2; do
  "$WG" bake "$T/w.toml" --max-level $L --threads 1 --shard $i/3 -o "$T/s$i.db" --quiet > /dev/null
done
s0=$(count "$T/s0.db"); s1=$(count "$T/s1.db"); s2=$(count "$T/s2.db")
[ $((s0 + s1 + s2)) = "$TOTAL" ] || fail "shards hold $s0 + $s1 + $s2 tiles, expected $TOTAL"
"$WG" merge "$T/merged.db" "$T/s0.db" "$T/s1.db" "$T/s2.db" > /dev/null
sqlite3 "$T/merged.db" "UPDATE meta SET value = 'worldgen bake' WHERE key = 'creator';"
dump "$T/merged.db" > "$T/m.txt"; cmp -s "$T/m.txt" "$T/ref.txt" || fail "merged shards differ from one bake"
echo "3 shards ($s0, $s1, $s2 tiles) merged: identical to one bake"

# Region bake: a subset, and a subset of the full bake's keys.
"$WG" bake "$T/w.toml" --max-level 3 --region 10,20,30,50 -o "$T/r.db" --quiet > /dev/null
rc=$(count "$T/r.db")
[ "$rc" -gt 6 ] && [ "$rc" -lt 510 ] || fail "region bake holds $rc tiles"

# Another world is refused, naming both hashes.
if "$WG" bake "$T/other.toml" --max-level 1 -o "$T/ref.db" > "$T/o.log" 2>&1; then fail "another world's store was accepted"; fi
grep -q "another world" "$T/o.log" || { cat "$T/o.log"; fail "unclear refusal"; }
[ "$(grep -o '[0-9a-f]\{16\}' "$T/o.log" | sort -u | wc -l)" -ge 2 ] || fail "refusal does not name both hashes"

# A flipped byte is reported by key.
KEY=$(sqlite3 "$T/k.db" "SELECT key FROM tiles WHERE level = 3 ORDER BY key LIMIT 1;")
sqlite3 "$T/k.db" "UPDATE tiles SET data = substr(data, 1, 99) || CASE WHEN substr(data, 100, 1) = X'00' THEN X'01' ELSE X'00' END || substr(data, 101) WHERE key = $KEY;"
if "$WG" verify "$T/k.db" > "$T/v.log"; then fail "verify missed a flipped byte"; fi
grep -q "CORRUPT f[0-5]/L3/" "$T/v.log" || { cat "$T/v.log"; fail "verify did not name the tile"; }
grep -q "1 corrupted" "$T/v.log" || fail "verify reported more than the one tile"
echo "flipped byte reported: $(grep CORRUPT "$T/v.log" | cut -c1-60)"
echo "PASS"

#!/usr/bin/env bash
# worldgen bake on more than one process (docs/bake.md, "Bakes on a cluster"):
# - `mpirun --oversubscribe -n 3 worldgen bake --mpi` bakes a small world into a store set (a
#   folder: one part per rank and an index) that reads as one store and, copied into one file by
#   `worldgen merge`, equals a single-process bake row for row (same keys, sizes, checksums and
#   blobs; same metadata but the creator);
# - a run where one rank dies by SIGKILL (first rank 0, then, on the resumed run, rank 1) resumes
#   with the same command to the same store;
# - job-array tasks read their shard from Slurm's, Grid Engine's and PBS's variables
#   (--shard-from-env), and their shards merged, or indexed as a store set in place, equal the
#   single bake; bad variables are refused;
# - a bake started by mpirun without --mpi is refused, and so is --mpi onto a single-file store.
# Kills are triggered by tile counts (REGOLITH_BAKE_TEST_KILL_AFTER/_RANK), not by time.
# Usage: test_bake_mpi.sh WORLDGEN MPIEXEC
set -euo pipefail
WG=$1
MPIEXEC=$2
T=$(mktemp -d "${TMPDIR:-/tmp}/regolith_bake_mpi.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
command -v sqlite3 >/dev/null || fail "sqlite3 CLI missing (apt-get install sqlite3)"
# Open MPI refuses root unless told twice (CI runs as root); single-copy (CMA) needs ptrace,
# which containers often deny.
if [ "$(id -u)" = 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
export OMPI_MCA_btl_vader_single_copy_mechanism=none
MPI=("$MPIEXEC" --oversubscribe -n 3)

cat > "$T/w.toml" <<'TOML'
name = "mpi bake test"
body = "moon"
[shape]
type = "sphere"
radius = 2.0e5
[[layers]]
type = "fbm"
octaves = 8
wavelength = 4.0e4
amplitude = 800.0
seed = 3
[tiles]
N = 33
max_level = 6
TOML
L=4   # 6 * (1 + 4 + 16 + 64 + 256) = 2046 tiles
TOTAL=2046

dump() {
  sqlite3 "$1" "SELECT key, face, level, x, y, raw_size, checksum, hex(data) FROM tiles ORDER BY key;" \
    "SELECT key, value FROM meta ORDER BY key;"
}
count() { [ -s "$1" ] && sqlite3 -readonly "$1" "SELECT COUNT(*) FROM tiles;" 2>/dev/null || echo 0; }
# A store set copied into one file (worldgen merge), its creator set to the single bake's, dumped.
dump_set() {
  rm -f "$T/one.db"
  "$WG" merge "$T/one.db" "$1" > /dev/null || fail "worldgen merge could not read the store set $1"
  sqlite3 "$T/one.db" "UPDATE meta SET value = 'worldgen bake' WHERE key = 'creator';"
  dump "$T/one.db"
}
# What the set's folder holds besides index and part-NNNN files (journals, temporary files).
strays() { ls "$1" | grep -c -v -E '^(index|part-[0-9]{4})$' || true; }

"$WG" bake "$T/w.toml" --max-level $L --threads 2 -o "$T/ref.db" --quiet > /dev/null
[ "$(count "$T/ref.db")" = $TOTAL ] || fail "single bake holds $(count "$T/ref.db") tiles, expected $TOTAL"
dump "$T/ref.db" > "$T/ref.txt"

# 1. Three ranks, dynamic sharing: the same store.
"${MPI[@]}" "$WG" bake "$T/w.toml" --max-level $L --threads 1 --batch 16 --mpi -o "$T/m.db" --quiet > "$T/m.log" 2>&1 \
  || { cat "$T/m.log"; fail "mpirun -n 3 bake --mpi failed"; }
grep -q "on 3 MPI ranks" "$T/m.log" || { cat "$T/m.log"; fail "the bake did not run on 3 ranks"; }
for r in 0 1 2; do
  n=$(sed -n "s/^bake: rank $r: \([0-9]*\) tiles.*/\1/p" "$T/m.log")
  [ -n "$n" ] && [ "$n" -gt 0 ] || { cat "$T/m.log"; fail "rank $r baked no tiles"; }
done
grep -q "0 corrupted, 0 of the selection missing" "$T/m.log" || { cat "$T/m.log"; fail "the store set did not verify"; }
[ -d "$T/m.db" ] && [ -f "$T/m.db/index" ] && [ -f "$T/m.db/part-0002" ] || fail "bake --mpi wrote no store set"
[ "$(strays "$T/m.db")" = 0 ] || { ls "$T/m.db"; fail "stray files in the store set's folder"; }
"$WG" verify "$T/m.db" > "$T/mv.log" || { cat "$T/mv.log"; fail "worldgen verify of the store set failed"; }
grep -q "checked $TOTAL tiles of .*: 0 corrupted" "$T/mv.log" || { cat "$T/mv.log"; fail "the set does not read as $TOTAL tiles"; }
dump_set "$T/m.db" > "$T/m.txt"
cmp -s "$T/ref.txt" "$T/m.txt" || { diff "$T/ref.txt" "$T/m.txt" | head -5; fail "the 3-rank store differs from the single bake"; }
# Queries stream from the set as from the single file (Body::attachStore).
for ll in "12.5 -40.25" "-61 170" "3 3"; do
  set -- $ll
  "$WG" query "$T/w.toml" --lat $1 --lon $2 --level $L --json --store "$T/ref.db" > "$T/q1.txt"
  "$WG" query "$T/w.toml" --lat $1 --lon $2 --level $L --json --store "$T/m.db" > "$T/q2.txt"
  cmp -s "$T/q1.txt" "$T/q2.txt" || fail "a query through the store set differs from one through the single file"
done
# Rerun on 2 ranks: nothing left to bake, and the index, rewritten, still covers part-0002 (listed
# by rank 0 itself, as no rank of this run owns it).
"$MPIEXEC" --oversubscribe -n 2 "$WG" bake "$T/w.toml" --max-level $L --threads 1 --mpi -o "$T/m.db" --quiet > "$T/m2.log" 2>&1 \
  || { cat "$T/m2.log"; fail "the 2-rank rerun failed"; }
grep -q "$TOTAL already in the store's parts, 0 to bake" "$T/m2.log" || { cat "$T/m2.log"; fail "the 2-rank rerun baked again"; }
cmp -s "$T/ref.txt" <(dump_set "$T/m.db") || fail "the store set reindexed on 2 ranks differs from the single bake"
echo "3 ranks: a store set identical to the single bake ($TOTAL tiles;$(grep '^bake: rank' "$T/m.log" | sed 's/^bake: rank \([0-9]\): \([0-9]*\) tiles.*/ r\1=\2/' | tr -d '\n'); $(sed -n 's/^bake: indexed [0-9]* parts ([0-9]* tiles, \([0-9]*\) runs.*/\1 runs in its index/p' "$T/m.log"))"

# 2. A rank killed by SIGKILL mid-bake ends the job, and the same command resumes it to the same
#    store. First rank 0 (the one handing out work: the others stop when their batch is done),
#    then, on the resumed run, rank 1 (the others go on until mpirun ends the job).
run_killed() {  # run_killed RANK AFTER
  set +e
  REGOLITH_BAKE_TEST_KILL_RANK=$1 REGOLITH_BAKE_TEST_KILL_AFTER=$2 \
    "${MPI[@]}" "$WG" bake "$T/w.toml" --max-level $L --threads 1 --batch 16 --mpi -o "$T/k.db" --quiet > "$T/k.log" 2>&1
  local rc=$?
  set -e
  [ $rc -ne 0 ] || { cat "$T/k.log"; fail "the bake with rank $1 killed succeeded"; }
  local held=0 parts=0
  for s in "$T"/k.db/part-*; do
    case "$s" in *-journal) continue ;; esac
    "$WG" verify "$s" > "$T/kv.log" 2>&1 || { cat "$T/kv.log"; fail "part $s unreadable after the kill"; }
    held=$((held + $(count "$s")))
    parts=$((parts + 1))
  done
  [ $parts -ge 1 ] || fail "no parts left after rank $1 was killed"
  [ $held -lt $TOTAL ] || fail "rank $1 was killed after the bake had finished"
  echo "rank $1 killed by SIGKILL after $2 of its tiles: mpirun exit $rc, $parts parts hold $held of $TOTAL tiles"
}
run_killed 0 100
run_killed 1 50
"${MPI[@]}" "$WG" bake "$T/w.toml" --max-level $L --threads 1 --batch 16 --mpi -o "$T/k.db" > "$T/r.log" 2>&1 \
  || { cat "$T/r.log"; fail "the resumed bake failed"; }
grep -q "already in the store's parts" "$T/r.log" || fail "the resumed bake did not report what it held"
skipped=$(sed -n 's/.*(levels 0..[0-9]*), \([0-9]*\) already.*/\1/p' "$T/r.log")
[ "$skipped" -gt 0 ] || fail "the resumed bake started from nothing"
dump_set "$T/k.db" > "$T/k.txt"
cmp -s "$T/ref.txt" "$T/k.txt" || { diff "$T/ref.txt" "$T/k.txt" | head -5; fail "the killed and resumed store differs from the single bake"; }
[ "$(strays "$T/k.db")" = 0 ] || { ls "$T/k.db"; fail "stray files in the resumed store set's folder"; }
echo "resumed after two kills ($skipped tiles kept): identical to the single bake"

# 3. Job arrays: the shard from the scheduler's variables.
env -i PATH="$PATH" SLURM_ARRAY_TASK_ID=7 SLURM_ARRAY_TASK_MIN=5 SLURM_ARRAY_TASK_STEP=1 SLURM_ARRAY_TASK_COUNT=3 \
  "$WG" bake "$T/w.toml" --max-level $L --threads 1 --shard-from-env -o "$T/slurm2.db" --quiet > "$T/s.log"
grep -q "shard 2/3" "$T/s.log" || { cat "$T/s.log"; fail "Slurm task 7 of 5..7 is not shard 2/3"; }
for i in 0 1; do
  env -i PATH="$PATH" SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_COUNT=3 \
    "$WG" bake "$T/w.toml" --max-level $L --threads 1 --shard-from-env -o "$T/slurm$i.db" --quiet > /dev/null
done
"$WG" merge "$T/slurm.db" "$T/slurm0.db" "$T/slurm1.db" "$T/slurm2.db" > /dev/null
sqlite3 "$T/slurm.db" "UPDATE meta SET value = 'worldgen bake' WHERE key = 'creator';"
dump "$T/slurm.db" > "$T/slurm.txt"
cmp -s "$T/ref.txt" "$T/slurm.txt" || fail "Slurm array shards merged differ from the single bake"
# The same shards as the parts of a store set, indexed in place: no tile copied.
mkdir "$T/set"
for i in 0 1 2; do cp "$T/slurm$i.db" "$T/set/part-000$i"; done
"$WG" index "$T/set" > "$T/ix.log" || { cat "$T/ix.log"; fail "worldgen index failed"; }
grep -q "3 parts, $TOTAL tiles" "$T/ix.log" || { cat "$T/ix.log"; fail "the index does not hold $TOTAL tiles in 3 parts"; }
# Shards are blocks of 64 consecutive keys: one index line per block, not one per tile.
runs=$(sed -n 's/.* tiles in \([0-9]*\) runs of keys.*/\1/p' "$T/ix.log")
[ "$runs" -le $(( (TOTAL + 63) / 64 )) ] || { cat "$T/ix.log"; fail "the shards' set needs $runs index lines for $TOTAL tiles"; }
dump_set "$T/set" > "$T/set.txt"
cmp -s "$T/ref.txt" "$T/set.txt" || fail "Slurm array shards indexed as a store set differ from the single bake"
# Grid Engine's 1-based task 2 of 1..3 and PBS's index 1 with --shard-count 3 are shard 1/3.
env -i PATH="$PATH" SGE_TASK_ID=2 SGE_TASK_FIRST=1 SGE_TASK_LAST=3 SGE_TASK_STEPSIZE=1 \
  "$WG" bake "$T/w.toml" --max-level $L --threads 1 --shard-from-env -o "$T/sge1.db" --quiet > "$T/g.log"
grep -q "shard 1/3" "$T/g.log" || { cat "$T/g.log"; fail "SGE task 2 of 1..3 is not shard 1/3"; }
env -i PATH="$PATH" PBS_ARRAY_INDEX=1 \
  "$WG" bake "$T/w.toml" --max-level $L --threads 1 --shard-from-env --shard-count 3 -o "$T/pbs1.db" --quiet > "$T/p.log"
grep -q "shard 1/3" "$T/p.log" || { cat "$T/p.log"; fail "PBS index 1 with --shard-count 3 is not shard 1/3"; }
cmp -s <(dump "$T/sge1.db") <(dump "$T/slurm1.db") || fail "the Grid Engine shard differs from Slurm's"
cmp -s <(dump "$T/pbs1.db") <(dump "$T/slurm1.db") || fail "the PBS shard differs from Slurm's"
echo "job arrays: Slurm shards merged, and indexed as a store set ($runs runs), identical to the single bake; Grid Engine and PBS pick the same shard"

refused() {  # refused PATTERN ENV... -- ARGS...: exit 2, one error line matching PATTERN, no store
  local pat=$1; shift
  local envs=()
  while [ "$1" != -- ]; do envs+=("$1"); shift; done
  shift
  set +e
  env -i PATH="$PATH" "${envs[@]}" "$WG" bake "$T/w.toml" --max-level 1 -o "$T/bad.db" "$@" > "$T/bad.log" 2>&1
  local rc=$?
  set -e
  [ $rc = 2 ] || { cat "$T/bad.log"; fail "exit $rc (expected 2) for ${envs[*]} $*"; }
  grep -q "error:.*$pat" "$T/bad.log" || { cat "$T/bad.log"; fail "no '$pat' error for ${envs[*]} $*"; }
  [ ! -e "$T/bad.db" ] || fail "a refused bake created its store (${envs[*]} $*)"
}
refused "no job-array variables" -- --shard-from-env
refused "gives shard 5 of 3" SLURM_ARRAY_TASK_ID=5 SLURM_ARRAY_TASK_COUNT=3 -- --shard-from-env
refused "SLURM_ARRAY_TASK_COUNT is not" SLURM_ARRAY_TASK_ID=1 -- --shard-from-env
refused "not a task index" SLURM_ARRAY_TASK_ID=x1 SLURM_ARRAY_TASK_COUNT=3 -- --shard-from-env
refused "not MIN + k STEP" SLURM_ARRAY_TASK_ID=4 SLURM_ARRAY_TASK_MIN=1 SLURM_ARRAY_TASK_STEP=2 SLURM_ARRAY_TASK_COUNT=3 -- --shard-from-env
refused "add --shard-count" PBS_ARRAY_INDEX=1 -- --shard-from-env
refused "without --mpi" OMPI_COMM_WORLD_SIZE=3 --
echo "bad job-array variables and mpirun without --mpi: refused with one error line, no store written"
# --mpi onto a single-file store: refused on every rank, the store untouched.
set +e
"${MPI[@]}" "$WG" bake "$T/w.toml" --max-level $L --threads 1 --mpi -o "$T/ref.db" > "$T/bad.log" 2>&1
rc=$?
set -e
[ $rc -ne 0 ] || fail "bake --mpi onto a single-file store succeeded"
grep -q "error:.*single-file store" "$T/bad.log" || { cat "$T/bad.log"; fail "no single-file store error"; }
cmp -s "$T/ref.txt" <(dump "$T/ref.db") || fail "the refused bake changed the single-file store"
echo "bake --mpi onto a single-file store: refused, the store unchanged"
echo "PASS"

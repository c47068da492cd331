#!/usr/bin/env bash
# run_fuzz.sh FUZZER RUNS SEEDER|- [CORPUS_DIR...]: a fixed-seed, fixed-length libFuzzer run over
# the corpus (the seeder, when given, writes more seeds first). New inputs go to a temporary
# folder, never into the source tree. Prints the corpus size and the run's figures.
set -euo pipefail
FUZZER=$1; RUNS=$2; SEEDER=$3; shift 3
T=$(mktemp -d "${TMPDIR:-/tmp}/regolith_fuzz.XXXXXX")
trap 'rm -rf "$T"' EXIT
mkdir "$T/new" "$T/seeds"
if [ "$SEEDER" != "-" ]; then "$SEEDER" "$T/seeds"; fi
n=$(find "$T/seeds" "$@" -type f | wc -l)
echo "corpus: $n files"
start=$(date +%s.%N)
# -malloc_limit_mb: an allocation sized by the input beyond 1 GiB is a failure; -timeout: an
# input taking over 20 s is a hang.
"$FUZZER" -seed=1 -runs="$RUNS" -max_len=1048576 -malloc_limit_mb=1024 -rss_limit_mb=4096 -timeout=20 \
  -print_final_stats=1 "$T/new" "$T/seeds" "$@" 2>&1 | tail -25
rc=${PIPESTATUS[0]}
end=$(date +%s.%N)
awk -v a="$start" -v b="$end" -v r="$RUNS" -v c="$rc" 'BEGIN { printf "fuzz: %s runs in %.1f s (exit %d)\n", r, b - a, c }'
exit "$rc"

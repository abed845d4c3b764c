#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan) in build-fuzz/ and runs each for a fixed
# number of inputs from a fixed seed, two at a time; any crash, leak, UB report or timeout fails.
# A count, not a time: the same commit explores the same inputs on every machine, so a run that
# passed here passes in CI (a time limit made CI find what the local run had not reached).
# A finding is written to build-fuzz/findings/<target>/; keep it in tests/fuzz/regressions/
# <target>/ (the normal tests replay it). Usage: tests/fuzz/run.sh [RUNS_PER_TARGET] (default
# 200000; each target also stops after 300 s, which a slow machine may reach first).
set -euo pipefail
cd "$(dirname "$0")/../.."
runs="${1:-200000}"
export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ >/dev/null
cmake --build build-fuzz -j"$(nproc)" >/dev/null
targets=$(cd tests/fuzz/targets && ls *.cpp | sed 's/\.cpp$//')
run_one() {  # target seconds
  local t=$1 work=build-fuzz/work/$1
  rm -rf "$work" "build-fuzz/findings/$t"
  mkdir -p "$work" "build-fuzz/findings/$t"
  # The corpus grows in work/ only: the checked-in seeds stay as they are.
  if build-fuzz/fuzz_"$t" -seed=1 -runs="$2" -max_total_time=300 -rss_limit_mb=2048 -timeout=10 -max_len=4096 \
       -print_final_stats=1 -artifact_prefix="build-fuzz/findings/$t/" \
       "$work" tests/fuzz/corpus/"$t" tests/fuzz/regressions/"$t" >"build-fuzz/$t.log" 2>&1; then
    echo "fuzz: $t: $(grep -o 'stat::number_of_executed_units: *[0-9]*' "build-fuzz/$t.log" | grep -o '[0-9]*$') runs, no finding"
  else
    echo "fuzz: $t: FOUND a crash (build-fuzz/$t.log, build-fuzz/findings/$t/):"
    grep -m3 -E 'ERROR|runtime error|deadly signal|SUMMARY' "build-fuzz/$t.log" || tail -5 "build-fuzz/$t.log"
    return 1
  fi
}
export -f run_one
printf '%s\n' $targets | xargs -P "$(nproc)" -I{} bash -c "run_one {} $runs"

#!/usr/bin/env bash
# End-to-end tests of the uslc binary: outputs, JSON shape, error paths (exit 2, one line,
# nothing written).
uslc=$1
source "$(dirname "$0")/common.sh"

# The paper's G1 case as JSON: every documented key present, numbers sane.
"$uslc" step --plant "8/(s^2+0.878*s+21.5)" --pid 90,3,1,100 --json > "$work/g1.json" 2> "$work/err"
check "step --json exits 0" test $? -eq 0
check "step --json shape" $py - "$work/g1.json" <<'PY'
import json, sys, math
j = json.load(open(sys.argv[1]))
std = ["rise_time", "settling_time", "overshoot", "undershoot", "peak", "peak_time", "steady_state"]
assert all(k in j["standard"] for k in std), j
assert all(k in j["paper"] for k in ["overshoot", "error", "rise_time", "settling_time"]), j
assert all(k in j for k in ["iae", "ise", "itae", "itse", "energy", "cost"]), j
assert abs(j["standard"]["steady_state"] - 1.0) < 1e-9
assert 0 < j["standard"]["rise_time"] < 1 and j["cost"] > 0
PY

# Open loop of 1/(s+1): rise time ln 9, settling ln 50 (within one sample).
"$uslc" step --plant "1/(s+1)" --open-loop --ts 0.001 --duration 10 --json > "$work/ol.json"
check "open loop first order" $py - "$work/ol.json" <<'PY'
import json, sys, math
j = json.load(open(sys.argv[1]))["standard"]
assert abs(j["rise_time"] - math.log(9)) <= 1.5e-3, j
assert abs(j["settling_time"] - math.log(50)) <= 1.5e-3, j
PY

# CSV: header and one line per sample.
"$uslc" step --plant "1/(s+1)" --pid 1,1,0 --ts 0.01 --duration 1 --csv "$work/r.csv" > /dev/null
check "csv header" test "$(head -1 "$work/r.csv")" = "t,r,y,u"
check "csv rows" test "$(wc -l < "$work/r.csv")" -eq 102

# The readable table names the indicators.
"$uslc" step --plant "8/(s^2+0.878*s+21.5)" --pid 90,3,1 > "$work/table.txt"
check "table" grep -q "settling time" "$work/table.txt"

# Bad input: exit 2, one line on stderr, nothing written.
expect_error() {  # expect_error NAME PATTERN ARGS...
  local name=$1 pattern=$2
  shift 2
  rm -f "$work/bad.csv"
  "$uslc" "$@" --csv "$work/bad.csv" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
  check "$name: nothing written" test ! -e "$work/bad.csv" -a ! -s "$work/out"
}
expect_error "syntax" "position" step --plant "8/(s^2+1"
expect_error "improper" "improper" step --plant "s^2/(s+1)"
expect_error "gains" "not a number" step --plant "1/(s+1)" --pid 1,abc,0
expect_error "gain count" "KP,KI,KD" step --plant "1/(s+1)" --pid 1,2
expect_error "sample time" "sample time" step --plant "1/(s+1)" --ts 0
expect_error "duration" "duration" step --plant "1/(s+1)" --duration -1
expect_error "missing plant" "plant" step

# uslc dataset: header, row count, determinism across threads, shards that concatenate (the
# first file whole, the others without their header line) to the unsharded file, bad arguments.
ds() { "$uslc" dataset --plants 5 --seed 3 --rows-per-plant 4 --augment 1 --quiet "$@"; }
ds --out "$work/ds.csv" > "$work/ds.out" 2> "$work/err"
check "dataset exits 0" test $? -eq 0
check "dataset header" grep -q "^plant_id,family,.*,dlnk_kp,dlnk_ki,dlnk_kd$" "$work/ds.csv"
check "dataset rows" test "$(wc -l < "$work/ds.csv")" -eq 41
check "dataset summary" grep -q "wrote 40 rows" "$work/ds.out"
ds --threads 1 --out "$work/ds1.csv" > /dev/null
check "dataset threads" cmp -s "$work/ds.csv" "$work/ds1.csv"
for i in 0 1 2; do ds --shard $i/3 --out "$work/shard$i.csv" > /dev/null; done
{ cat "$work/shard0.csv"; tail -n +2 "$work/shard1.csv"; tail -n +2 "$work/shard2.csv"; } > "$work/joined.csv"
check "dataset shards concatenate" cmp -s "$work/ds.csv" "$work/joined.csv"
check "dataset shards disjoint" test "$(cut -d, -f1 "$work/shard1.csv" | tail -n +2 | sort -u | tr '\n' ' ')" = "1 2 "
ds --out "$work/ds.csv" --expert-log "$work/log.csv" > /dev/null
check "dataset expert log" $py - "$work/log.csv" "$work/ds.csv" <<'PY'
import csv, sys, math
log = list(csv.DictReader(open(sys.argv[1])))
rows = list(csv.DictReader(open(sys.argv[2])))
assert {r["plant_id"] for r in log} == {str(i) for i in range(5)}, "every plant has records"
assert all(math.isfinite(float(r["objective"])) for r in log)
for r in rows:  # ln K_i + d ln K = ln K*
    for k in ("kp", "ki", "kd"):
        assert abs(math.log(float(r[k])) + float(r["dlnk_" + k]) - math.log(float(r["kstar_" + k]))) < 1e-9
assert {r["augmented"] for r in rows} == {"0", "1"}
PY
# Built with MPI (USLC_WITH_MPI): two ranks make the same file as one process.
if "$uslc" dataset --help | grep -q "Built with MPI" && command -v mpirun > /dev/null; then
  # LeakSanitizer (CI's sanitizer build) reports Open MPI's own allocations: not ours to check.
  ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" \
    mpirun -n 2 --allow-run-as-root --oversubscribe "$uslc" dataset --plants 5 --seed 3 \
      --rows-per-plant 4 --augment 1 --quiet --out "$work/mpi.csv" > "$work/mpi.out" 2> "$work/err"
  check "dataset mpirun -n 2 exits 0" test $? -eq 0
  check "dataset mpirun -n 2 equals one process" cmp -s "$work/ds.csv" "$work/mpi.csv"
  check "dataset mpirun -n 2 one summary" test "$(grep -c "wrote 40 rows" "$work/mpi.out")" -eq 1
else
  echo "skip dataset mpirun (uslc built without MPI or no mpirun)"
fi
expect_dataset_error() {  # expect_dataset_error NAME PATTERN ARGS...
  local name=$1 pattern=$2
  shift 2
  rm -f "$work/bad.csv"
  "$uslc" dataset "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
  check "$name: nothing written" test ! -e "$work/bad.csv" -a ! -s "$work/out"
}
expect_dataset_error "dataset shard index" "index must be in" --plants 4 --shard 2/2 --out "$work/bad.csv"
expect_dataset_error "dataset shard syntax" "expected I/N" --plants 4 --shard 2 --out "$work/bad.csv"
expect_dataset_error "dataset shard number" "not an integer" --plants 4 --shard a/2 --out "$work/bad.csv"
expect_dataset_error "dataset plants" "plants must be in \[1, 100000000\], got 0" --plants 0 --out "$work/bad.csv"
expect_dataset_error "dataset rows" "rows-per-plant" --plants 2 --rows-per-plant 0 --out "$work/bad.csv"
expect_dataset_error "dataset bias" "bias" --plants 2 --bias 1.5 --out "$work/bad.csv"
expect_dataset_error "dataset out" "out" --plants 2

# uslc step --case scores J as the tuner does: the case's targets, weights and indicator set
# (G1: paper indicators, absolute; ah-fopdt-t5: standard, relative), equal to tune's first
# experiment, which runs the case's initial gains.
src=$2
for c in g1-paper ah/ah-fopdt-t5; do
  "$uslc" step --case "$src/cases/$c.toml" --json > "$work/step-case.json"
  check "step --case $c exits 0" test $? -eq 0
  "$uslc" tune "$src/cases/$c.toml" --json > "$work/tune-case.json" 2> /dev/null
  check "step --case $c: J equals tune's first experiment" $py - "$work/step-case.json" "$work/tune-case.json" <<'PY'
import json, sys
step, tune = (json.load(open(f)) for f in sys.argv[1:3])
first = tune["history"][0]["cost"]
assert abs(step["cost"] - first) <= 1e-12 * abs(first), (step["cost"], first)
PY
done
"$uslc" step --case "$src/cases/g1-paper.toml" --duration 4 --pid 40,2,0.5 > "$work/over.txt"
check "step --case: the flags given override the case" grep -q "^controller   Kp=40 Ki=2 Kd=0.5 N=100" "$work/over.txt"
check "step --case: J says whose targets" grep -q "^cost J (the case's targets)" "$work/over.txt"
check "step without a case: the paper's targets" grep -q "^cost J (the paper's targets)" "$work/table.txt"
expect_error "step without plant or case" "--plant or --case is required" step --pid 1,0,0

finish "CLI"

#!/usr/bin/env bash
# End-to-end test of uslc bench sim on a small run: the JSON shape, uslc's responses equal to
# scipy's and Octave control's lsim to 1e-9 (accuracy, not speed), and the error paths.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"

"$uslc" bench sim --json --samples 500 --repeats 1 --peer-repeats 1 --max-order 3 --batch 4 \
  > "$work/sim.json" 2> "$work/err"
check "bench sim --json exits 0" test $? -eq 0
check "bench sim: shape and accuracy against both peers" /usr/bin/python3 - "$work/sim.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
for k in ["samples", "uslc_us", "scipy_us", "speedup", "max_abs_error", "octave_us", "octave_max_abs_error",
          "g2a", "orders", "batch", "load_average"]:
    assert k in j, k
assert [r["order"] for r in j["orders"]] == [1, 2, 3]
for r in [j["g2a"]] + j["orders"]:
    assert r["samples"] == 500, r
    assert r["states"] == (6 if r["plant"] == "G2A" else r["order"] + 2), r
    for peer in ["scipy", "octave"]:
        assert r["peers"][peer]["max_abs_error"] <= 1e-9, (r["plant"], peer, r["peers"][peer])
assert {(b["form"], b["threads"]) for b in j["batch"]["runs"]} == {
    ("run_batch", 1), ("run_batch", 2), ("parallel_for, reused buffers", 1), ("parallel_for, reused buffers", 2)}
assert all(b["samples_per_experiment"] == 4001 for b in j["batch"]["runs"])
PY

expect_error() {
  local name=$1 pattern=$2
  shift 2
  "$uslc" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
}
expect_error "unknown peer" "matlab" bench sim --peers scipy,matlab
expect_error "order out of range" "max-order" bench sim --max-order 9
# After the progress lines, the error names the missing script.
USLC_PEERS_DIR="$work/none" "$uslc" bench sim --max-order 1 --peers scipy --batch 2 > "$work/out" 2> "$work/err"
check "missing peer script: exit 2" test $? -eq 2
check "missing peer script: message" grep -q "^uslc: error: bench: peer script not found: $work/none/scipy_lsim.py$" "$work/err"

finish "bench sim"

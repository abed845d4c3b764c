#!/usr/bin/env bash
# End-to-end tests of uslc tune, train and policy: JSON shape, report files, error paths.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"

# A tune of the paper's G1 case with the shipped policy: the documented JSON keys, and a best
# that is never worse than the initial gains. G1 ends without meeting its threshold or target
# (it settles at J 0.0168 > 0.01; its verified loop overshoots 13 %, docs/TUNING.md): exit 3.
"$uslc" tune cases/g1-paper.toml --json --quiet > "$work/tune.json" 2> "$work/err"
rc=$?
check "tune --json exits 3 (ended without meeting the target)" test $rc -eq 3
check "tune --json shape" $py - "$work/tune.json" $rc <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
for k in ["converged", "cycles", "experiments", "initial", "best", "max_overshoot_during_learning",
          "history", "unsafe", "aborted", "verified", "verification", "accomplished", "safety"]:
    assert k in j, k
assert j["accomplished"] == (sys.argv[2] == "0")
v = j["verification"]
assert v["ran"] and v["experiments"] >= 1 and v["window"] >= 2.0, v
assert set(v) >= {"verified", "reason", "overshoot", "rise_time", "settling_time", "peak_abs_u", "target_met"}
assert j["verified"] == v["verified"] and (v["verified"] or v["reason"])
assert j["unsafe"] == sum(c["unsafe"] for c in j["history"]) and j["aborted"] == sum(c["aborted"] for c in j["history"])
assert all(c["unsafe"] == (c["unsafe_reason"] != "") for c in j["history"])
for side in ["initial", "best"]:
    assert set(j[side]) >= {"gains", "cost", "indicators"}, j[side].keys()
    assert set(j[side]["indicators"]) >= {"standard", "paper", "iae", "cost"}
assert j["best"]["cost"] <= j["initial"]["cost"]
assert len(j["history"]) + v["experiments"] == j["experiments"] >= 2
h = j["history"][0]
assert set(h) >= {"cycle", "gains", "cost", "accepted", "predicted", "step", "indicators", "unsafe"}
PY

# A case that meets its target and verifies exits 0; one whose only gains break a constraint
# (an effort bound no loop of G1 keeps) says "not verified" and exits 3.
sed 's/^threshold = 0.01/threshold = 0.05/' cases/g1-paper.toml > "$work/easy.toml"
"$uslc" tune "$work/easy.toml" --json --quiet > "$work/easy.json" 2> "$work/err"
check "tune: threshold met and verified: exit 0" test $? -eq 0
printf '\n[safety]\nmax_abs_u = 0.001\n' | cat cases/g1-paper.toml - > "$work/strict.toml"
"$uslc" tune "$work/strict.toml" --quiet > "$work/strict.out" 2> "$work/err"
check "tune: not verified: exit 3" test $? -eq 3
check "tune: not verified says why" grep -q "NOT verified.*not verified: |u|" "$work/strict.out"

# Every baseline through the same case: the same JSON shape, never worse than the initial gains.
for m in nelder-mead bobyqa random ziegler-nichols simc amigo mrac; do
  "$uslc" tune cases/g1-paper.toml --method $m --json --quiet > "$work/$m.json" 2> "$work/err"
  rc=$?
  check "tune --method $m exits 0 or 3" test $rc -eq 0 -o $rc -eq 3
  check "tune --method $m shape" $py - "$work/$m.json" $rc $m <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert j["best"]["cost"] <= j["initial"]["cost"]
assert len(j["history"]) + j["verification"]["experiments"] == j["experiments"]
assert len(j["history"]) <= 100
assert j["accomplished"] == (sys.argv[2] == "0")
if sys.argv[3] in ("ziegler-nichols", "simc", "amigo"):  # a rule: exit 0 when its loop verifies
    assert j["verified"] == (sys.argv[2] == "0"), (j["verified"], sys.argv[2])
PY
done

# --out writes the report: data, figures and the page.
"$uslc" tune cases/g1-paper.toml --out "$work/report" --quiet > /dev/null 2>&1
check "tune --out exits 3 (G1 as above)" test $? -eq 3
check "report page shows the verification" grep -q "erified on a" "$work/report/index.html"
for f in cycles.csv responses.csv report.json index.html responses.svg cost.svg delta.svg gains.svg surface.svg; do
  check "report has $f" test -s "$work/report/$f"
done
check "no temporary files left" test -z "$(find "$work/report" -name '*.tmp*')"
check "cycles.csv names each cycle's move and refiner" $py - "$work/report/cycles.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) <= 100 and rows[0]["move"] == "model", (len(rows), rows[0]["move"])
moves = {r["move"] for r in rows}
assert moves <= {"model", "policy", "explore", "refine", "restart", "grow", "hold"}, moves
assert rows[-1]["move"] == "hold"  # the stop ends learning: the best gains are kept
episodes = [[]]  # a grown window starts learning again there (docs/TUNING.md)
for r in rows:
    episodes[-1].append(r)
    if r["move"] == "grow":
        episodes.append([])
for e in episodes:
    assert sum(r["move"] == "model" for r in e) <= 8  # model_proposals
    assert sum(r["move"] == "restart" for r in e) <= 5  # at most descents - 1 = 5 later descents
for r in rows:
    assert (r["refiner"] != "") == (r["move"] == "refine"), r
    assert r["refiner"] in ("", "least-squares", "nelder-mead", "bobyqa"), r["refiner"]
assert any(r["refiner"] == "least-squares" for r in rows)  # g1-paper refines by default
PY

# Errors: one line, exit 2.
expect_error() {
  local name=$1 pattern=$2
  shift 2
  "$uslc" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
}
sed 's/^cycles/cyles/' cases/g1-paper.toml > "$work/bad.toml"
expect_error "unknown key" "cyles" tune "$work/bad.toml"
printf '[plant]\ntransfer_function = "1/(s+1)"\n' > "$work/short.toml"
expect_error "missing table" "controller" tune "$work/short.toml"
expect_error "missing case" "bad-missing.toml" tune "$work/bad-missing.toml"
expect_error "unknown method" "method" tune cases/g1-paper.toml --method simplex
echo '{"format": "uslc-policy", "version": 1' > "$work/truncated.json"
expect_error "truncated model" "truncated.json" tune cases/g1-paper.toml --policy "$work/truncated.json"

# train and policy info on a small dataset.
"$uslc" dataset --plants 4 --seed 5 --out "$work/d.csv" > /dev/null 2>&1
"$uslc" train --data "$work/d.csv" --out "$work/m.json" --epochs 3 --json > "$work/train.json" 2> /dev/null
check "train exits 0" test $? -eq 0
"$uslc" policy info "$work/m.json" --json > "$work/info.json"
check "policy info shape" $py - "$work/info.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert j["architecture"]["layers"][0] == len(j["features"]) and j["architecture"]["layers"][-1] == 3, j["architecture"]
assert j["features"][:4] == ["paper_overshoot", "paper_error", "log_rise_ratio", "log_settle95_ratio"], j["features"]
assert j["label_space"] in ("log_gain", "paper_delta")
assert j["training"]["rows"] > 0
PY
"$uslc" policy evaluate "$work/m.json" --data "$work/d.csv" --json > "$work/eval.json"
check "policy evaluate" $py -c "import json; j=json.load(open('$work/eval.json')); assert 0 <= j['sign_agreement']['kp'] <= 1"
expect_error "train without data" "data" train --out "$work/x.json"

# The safety filter (docs/TUNING.md): a candidate it moves back or refuses is named on the cycle
# line and in --json, and no experiment of this case breaks a constraint (4 did without it).
"$uslc" tune cases/ah/ah-sopdt-t0.1.toml --json > "$work/filtered.json" 2> "$work/filtered.err"
check "the cycle line says filtered and why" grep -q "filtered: .* on model" "$work/filtered.err"
check "--json: filtered per cycle, none unsafe" $py - "$work/filtered.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
f = [c["filtered"] for c in j["history"] if c["filtered"]]
assert f and j["filtered"] == sum(1 for x in f if x["constraint"]), (j["filtered"], f)
assert all(x["reason"] and x["bound"] is None or x["predicted"] > x["bound"] for x in f), f
assert j["unsafe"] == 0 and j["filter_predictions"] > 0, (j["unsafe"], j["filter_predictions"])
PY

# --noise: measurement noise relative to the step, in every experiment command; seeded.
clean=$("$uslc" step --case cases/g2a.toml --json | $py -c "import json,sys; print(json.load(sys.stdin)['cost'])")
noisy=$("$uslc" step --case cases/g2a.toml --noise 0.01 --noise-seed 3 --json | $py -c "import json,sys; print(json.load(sys.stdin)['cost'])")
again=$("$uslc" step --case cases/g2a.toml --noise 0.01 --noise-seed 3 --json | $py -c "import json,sys; print(json.load(sys.stdin)['cost'])")
check "step --noise changes J, the same seed repeats it" test "$clean" != "$noisy" -a "$noisy" = "$again"
expect_error "step --noise below 0" "noise" step --case cases/g2a.toml --noise -0.1
"$uslc" tune cases/g2a.toml --noise 0.01 --seed 3 --json --quiet > "$work/noisy.json"
check "tune --noise: the experiments are noisy" $py - "$work/noisy.json" "$clean" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert abs(j["history"][0]["cost"] - float(sys.argv[2])) > 1e-9, j["history"][0]["cost"]  # not the clean J
PY
expect_error "tune --noise below 0" "noise" tune cases/g2a.toml --noise -1

finish "tune CLI"

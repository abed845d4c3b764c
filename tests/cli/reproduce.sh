#!/usr/bin/env bash
# End-to-end test of uslc reproduce on one case: the doc, the figures, and numbers that are
# those of `uslc tune --json` for the same case.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"

# An earlier run's files in the case's folder: the new report replaces it whole.
mkdir -p "$work/out/reproduction/g1-paper/responses"
echo stale > "$work/out/reproduction/g1-paper/responses/experiment-999.csv"
echo '{}' > "$work/out/reproduction/g1-paper/report.json"
"$uslc" reproduce --out "$work/out" --cases g1-paper --seeds 0 --quiet > /dev/null 2> "$work/err"
check "reproduce exits 0" test $? -eq 0
check "the case's report replaced whole" test ! -e "$work/out/reproduction/g1-paper/responses"
check "doc written" test -s "$work/out/REPRODUCTION.md"
check "numbers written" test -s "$work/out/reproduction/reproduction.json"
for f in responses.svg cost.svg delta.svg gains.svg cycles.csv report.json index.html; do
  check "figures: g1-paper/$f" test -s "$work/out/reproduction/g1-paper/$f"
done
check "no per-sample data by default" test ! -e "$work/out/reproduction/g1-paper/responses.csv"
check "no cost surface by default" test ! -e "$work/out/reproduction/g1-paper/surface.svg"
check "no temporary files left" test -z "$(find "$work/out" -name '*.tmp*')"
for f in responses.svg cost.svg; do
  check "doc shows $f" grep -q "(reproduction/g1-paper/$f)" "$work/out/REPRODUCTION.md"
done

# The same case through uslc tune: the doc's numbers are the tune's.
"$uslc" tune cases/g1-paper.toml --json --quiet > "$work/tune.json" 2> /dev/null
check "tune --json exits 3 (G1 ends without its target)" test $? -eq 3
check "numbers match uslc tune --json" $py - "$work/tune.json" "$work/out/reproduction/reproduction.json" \
  "$work/out/REPRODUCTION.md" <<'PY'
import json, sys
tune = json.load(open(sys.argv[1]))
rep = json.load(open(sys.argv[2]))
doc = open(sys.argv[3]).read()
(case,) = rep["cases"]
assert case["name"] == "g1-paper", case["name"]
assert case["best_cost"] == tune["best"]["cost"], (case["best_cost"], tune["best"]["cost"])
assert case["initial_cost"] == tune["initial"]["cost"]
assert case["cycles"] == tune["cycles"] and case["experiments"] == tune["experiments"]
assert case["max_overshoot_during_learning"] == tune["max_overshoot_during_learning"]
assert case["best_indicators"]["standard"] == tune["best"]["indicators"]["standard"]
s = tune["best"]["indicators"]["standard"]
# The doc's uslc row: overshoot, rise, settling, max overshoot while learning and J at 4 digits.
row = next(l for l in doc.splitlines() if l.startswith("| g1-paper | **uslc** |"))
cells = [c.strip() for c in row.strip("|").split("|")]
want = [f"{s['overshoot']:.4g}", f"{s['rise_time']:.4g}", f"{s['settling_time']:.4g}"]
assert cells[3:6] == want, (cells[3:6], want)
assert cells[8].startswith(f"{tune['max_overshoot_during_learning']:.4g} (initial "), cells[8]
assert cells[10] == f"{tune['best']['cost']:.4g}", cells[10]
# The paper's numbers beside them (Section 5.1.1, Figure 4).
paper = next(l for l in doc.splitlines() if l.startswith("| g1-paper | paper:"))
assert "Figure 4" in paper and "| 0.2 | 0.015 | 0.03 |" in paper, paper
assert case["paper"]["overshoot"] == 0.2
assert "## Targets" in doc and "only some cases were run" in doc
PY

# A bad case name: one line, exit 2.
"$uslc" reproduce --out "$work/bad" --cases g1-papr > "$work/out.txt" 2> "$work/err"
rc=$?
check "unknown case: exit 2" test $rc -eq 2
check "unknown case: one line" test "$(wc -l < "$work/err")" -eq 1
check "unknown case: message" grep -q "g1-papr" "$work/err"
check "unknown case: nothing written" test ! -e "$work/bad/REPRODUCTION.md"

finish "reproduce"

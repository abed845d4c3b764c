#!/usr/bin/env bash
# End-to-end test of uslc bench tuning on one plant with a small budget: the JSON shape of
# issue 6 (medians per method, plants), the figures, error paths.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"

# An earlier (longer) run's files in --out: the new run replaces the folder whole.
mkdir -p "$work/out"
echo stale > "$work/out/family-from-an-earlier-run.svg"
echo '{}' > "$work/out/bench-tuning.json"
"$uslc" bench tuning --quick --budget 12 --reference-evaluations 20 --plants lags-n2 --json --out "$work/out" \
  > "$work/bench.json" 2> "$work/err"
check "bench tuning exits 0" test $? -eq 0
check "--out replaced whole" test ! -e "$work/out/family-from-an-earlier-run.svg" -a -s "$work/out/bench-tuning.json"
check "progress on stderr" grep -q "best known J" "$work/err"
check "bench tuning --json shape" $py - "$work/bench.json" <<'PY'
import json, sys, math
j = json.load(open(sys.argv[1]))
methods = ["uslc", "nelder-mead", "bobyqa", "random", "ziegler-nichols", "simc", "amigo"]
for m in methods:
    assert set(j["medians"][m]) >= {"experiments_to_5pct", "final_cost", "iae", "overshoot", "ms"}, m
assert [p["name"] for p in j["plants"]] == ["ah-lags-n2"]
p = j["plants"][0]
assert p["family"] == "lags" and "lags" in j["families"]
best = p["best_known_cost"]
# The reference's global stage ran (3^3 points with --quick) and the optimisation went on from it.
assert p["model_optimisation_grid_cost"] is not None, p
assert best <= p["model_optimisation_cost"] <= p["model_optimisation_grid_cost"], p
for m in methods:
    r = p["methods"][m]
    # A run that settled keeps its final J for the rest of the budget.
    assert r["experiments"] <= 12 and len(r["trace"]) in (r["experiments"], 12), (m, r["experiments"])
    assert all(a >= b for a, b in zip(r["trace"], r["trace"][1:])), m   # best so far
    assert r["final_cost"] >= best - 1e-12, m                           # best known is the minimum
    assert r["ms"] is not None and r["ms"] >= 1.0, m                    # |S| peaks at >= 1
    e = r["experiments_to_5pct"]
    assert e is None or r["trace"][e - 1] <= 1.05 * best, m
for rule in ["ziegler-nichols", "simc", "amigo"]:
    assert p["methods"][rule]["experiments"] == 2, rule
assert j["settings"]["budget"] == 12
PY
check "bench tuning --json robust view" $py - "$work/bench.json" <<'PY'
import json, sys, math
j = json.load(open(sys.argv[1]))
methods = ["uslc", "nelder-mead", "bobyqa", "random", "ziegler-nichols", "simc", "amigo", "mrac"]
p = j["plants"][0]
best, rbest = p["best_known_cost"], p["robust_best_known_cost"]
# The plant has a model and its initial gains are robust: every robust field is a number.
assert rbest is not None and rbest >= best - 1e-15, (rbest, best)  # best known includes the robust optimum
assert p["robust_model_optimisation_cost"] >= rbest - 1e-15
assert 1.0 <= p["robust_model_optimisation_ms"] <= 2.0
inf = math.inf
nm = p["methods"]["nelder-mead"]["robust"]["final_cost"]
for m in methods:
    r, q = p["methods"][m], p["methods"][m]["robust"]
    t = [inf if x is None else x for x in q["trace"]]
    assert len(t) == len(r["trace"]), m
    assert all(a >= b for a, b in zip(t, t[1:])), m                     # best so far
    assert q["final_cost"] == t[-1] and q["final_cost"] >= rbest - 1e-15, m
    assert all(x >= rbest - 1e-15 for x in t), m
    assert 1.0 <= q["ms"] <= 2.0 and q["gains"] is not None, m
    # Every method but uslc keeps the least J of its non-diverged experiments, and the robust
    # ones are a subset; uslc also rejects candidates by its model-free Ms estimate.
    if m != "uslc":
        assert q["final_cost"] >= r["final_cost"] - 1e-15, m
    e = q["experiments_to_5pct"]
    first = next((i + 1 for i, x in enumerate(t) if x <= 1.05 * rbest), None)
    assert e == first, (m, e, first)
    e = q["experiments_to_nelder_mead_final"]
    first = next((i + 1 for i, x in enumerate(t) if x < inf and x <= nm), None)
    assert e == first, (m, e, first)
for m in methods:
    d = j["medians"][m]["robust"]
    assert d["plants"] == 1 and d["plants_with_robust_experiment"] == 1, m
    assert d["final_cost"] == p["methods"][m]["robust"]["final_cost"], m
    assert d["reached_5pct"] == (p["methods"][m]["robust"]["experiments_to_5pct"] is not None), m
    assert set(j["families"]["lags"][m]["robust"]) == set(d), m
t = j["targets"]
for k in ["robust_experiments_to_5pct_vs_nelder-mead", "robust_experiments_to_5pct_vs_bobyqa",
          "robust_reaches_nelder_mead_final_in_a_third", "experiments_to_5pct_vs_nelder-mead"]:
    assert isinstance(t[k]["met"], bool), k
PY
check "figure per family" test -s "$work/out/family-lags.svg"
check "json file" test -s "$work/out/bench-tuning.json"
check "no temporary files left" test -z "$(find "$work/out" -name '*.tmp*')"

expect_error() {
  local name=$1 pattern=$2
  shift 2
  "$uslc" "$@" > "$work/out.txt" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
}
expect_error "no plant matches" "plants" bench tuning --plants no-such-plant
expect_error "unknown method" "methods" bench tuning --plants lags-n2 --methods simplex
expect_error "unknown refinement" "refinement" bench tuning --plants lags-n2 --refinement newton

# The ablation switch: uslc alone with the Nelder-Mead refinement, the same shape.
"$uslc" bench tuning --quick --budget 12 --reference-evaluations 20 --plants lags-n2 --methods uslc \
  --refinement nelder-mead --json > "$work/nm.json" 2> /dev/null
check "bench tuning --refinement exits 0" test $? -eq 0
check "bench tuning --refinement runs uslc alone" $py - "$work/nm.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
assert list(j["medians"]) == ["uslc"], list(j["medians"])
assert j["plants"][0]["methods"]["uslc"]["experiments"] <= 12
PY

# --reference: the model optimisations of the first run, not run again; the best known J is
# still the minimum of it and this run's methods.
"$uslc" bench tuning --quick --budget 12 --plants lags-n2 --methods uslc --descents 1 \
  --reference "$work/out/bench-tuning.json" --json > "$work/ref.json" 2> /dev/null
check "bench tuning --reference exits 0" test $? -eq 0
check "bench tuning --reference reuses the reference" $py - "$work/out/bench-tuning.json" "$work/ref.json" <<'PY'
import json, sys
a, b = (json.load(open(f))["plants"][0] for f in sys.argv[1:])
for k in ["model_optimisation_cost", "model_optimisation_grid_cost", "model_optimisation_gains",
          "robust_model_optimisation_cost", "robust_model_optimisation_gains", "robust_model_optimisation_ms"]:
    assert a[k] == b[k], (k, a[k], b[k])
u = b["methods"]["uslc"]
assert b["robust_best_known_cost"] == min(b["robust_model_optimisation_cost"], u["robust"]["final_cost"])
assert b["best_known_cost"] == min(b["model_optimisation_cost"], u["final_cost"], b["robust_best_known_cost"])
PY
echo '{"plants": []}' > "$work/empty.json"
expect_error "reference without the plant" "has no plant ah-lags-n2" bench tuning --plants lags-n2 --reference "$work/empty.json"
expect_error "reference not JSON" "is not JSON" bench tuning --plants lags-n2 --reference "$work/err"
expect_error "reference missing" "cannot read" bench tuning --plants lags-n2 --reference "$work/no-such.json"
expect_error "descents 0" "descents" bench tuning --plants lags-n2 --descents 0
expect_error "model proposals -1" "model-proposals" bench tuning --plants lags-n2 --model-proposals -1

# --noise: uslc tunes clean and per noise seed with the case's own settings; each run's gains are
# scored on the clean plant. The ratios are checked against uslc tune and uslc step run here.
"$uslc" bench tuning --plants g2a --noise 0.01 --noise-seeds 2 --json \
  --out "$work/noise" > "$work/noise.json" 2> /dev/null
check "bench tuning --noise exits 0" test $? -eq 0
check "bench tuning --noise writes its JSON" cmp -s "$work/noise/bench-tuning-noise.json" <($py -c \
  'import json,sys; print(json.dumps(json.load(open(sys.argv[1])), indent=1))' "$work/noise.json")
check "bench tuning --noise: ratios as tune and step give them" \
  $py - "$work/noise.json" "$uslc" <<'PY'
import json, statistics, subprocess, sys
j, uslc = json.load(open(sys.argv[1])), sys.argv[2]
assert [p["name"] for p in j["plants"]] == ["g2a"], j["plants"]
assert j["settings"]["noise_seeds"] == [1, 2] and j["settings"]["noise"] == 0.01
o = j["plants"][0]["outcome"]
def run(*a):
    p = subprocess.run([uslc, *a, "--json"], capture_output=True, text=True)
    assert p.returncode in (0, 3), (a, p.returncode, p.stderr)  # 3: not verified, still a result
    return json.loads(p.stdout)
def step(g, window):
    return run("step", "--case", "cases/g2a.toml", "--pid", f"{g['kp']!r},{g['ki']!r},{g['kd']!r},{g['n']!r}",
               "--duration", repr(window))["cost"]
clean = run("tune", "cases/g2a.toml", "--quiet")
assert o["clean"]["window"] == clean["window"] and o["clean"]["experiments"] == clean["experiments"]
j0 = step(clean["best"]["gains"], clean["window"])
assert abs(o["clean"]["cost"] - j0) <= 1e-12 * j0, (o["clean"]["cost"], j0)
ratios = []
for r in o["runs"]:
    t = run("tune", "cases/g2a.toml", "--quiet", "--noise", "0.01", "--noise-seed", str(r["noise_seed"]))
    assert r["experiments"] == t["experiments"], r
    ratios.append(step(t["best"]["gains"], clean["window"]) / j0)
    assert abs(r["ratio"] - ratios[-1]) <= 1e-9 * ratios[-1], (r["ratio"], ratios[-1])
assert abs(o["median_ratio"] - statistics.median(ratios)) <= 1e-9 * o["median_ratio"]
s = j["summary"]["uslc"]
assert s["plants"] == 1 and s["median_ratio"] == o["median_ratio"] == s["worst_ratio"], s
PY
# A whole name selects that plant alone (ah-resonant-w1, not -w10 too); a rule is one experiment.
"$uslc" bench tuning --plants ah-resonant-w1,ah-lags --noise 0.01 --noise-seeds 1 --methods simc \
  --json > "$work/names.json" 2> /dev/null
check "bench tuning --plants: a whole name alone, a part every match" $py -c \
  'import json,sys; n=[p["name"] for p in json.load(open(sys.argv[1]))["plants"]]; assert n == ["ah-lags-n1", "ah-lags-n2", "ah-lags-n3", "ah-lags-n4", "ah-lags-n8", "ah-resonant-w1"], n' "$work/names.json"
"$uslc" bench tuning --plants g2a --quantum 0.01 --noise-seeds 3 --json > "$work/q.json" 2> /dev/null
check "bench tuning --quantum: one run (nothing random)" $py -c \
  'import json,sys; j=json.load(open(sys.argv[1])); assert j["settings"]["noise_seeds"] == [1] and len(j["plants"][0]["outcome"]["runs"]) == 1' "$work/q.json"
expect_error "noise with --reference" "clean run" bench tuning --plants g2a --noise 0.01 --reference "$work/out/bench-tuning.json"
expect_error "noise-time-fraction alone" "not set" bench tuning --plants g2a --noise-time-fraction 0.01
expect_error "noise negative" "noise" bench tuning --plants g2a --noise -0.01

finish "bench tuning CLI"

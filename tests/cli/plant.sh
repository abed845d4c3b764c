#!/usr/bin/env bash
# End-to-end tests of uslc tune --plant TF (a case derived from a first open-loop step and a
# spec), --print-case, tune - (a case on stdin) and the engineer's summary (both gain forms,
# the verified indicators, the margins on the plant model).
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"
lag='exp(-s)/(1+5*s)'

# --print-case prints a case file that reads back and tunes exactly as --plant does.
"$uslc" tune --plant "$lag" --print-case > "$work/lag.toml" 2> "$work/err"
check "--print-case exits 0" test $? -eq 0
check "--print-case is a case file with the balanced spec's targets" $py -c '
import sys, tomllib
c = tomllib.load(open(sys.argv[1], "rb"))
assert c["learning"]["max_sensitivity"] == 1.6 and c["target"]["overshoot"] == 0.05, c
assert c["plant"]["transfer_function"] == "exp(-s)/(1+5*s)" and c["target"]["scale"] == "relative", c
' "$work/lag.toml"
"$uslc" tune "$work/lag.toml" --json --quiet > "$work/from-file.json" 2> "$work/err"
rc_file=$?
check "the printed case tunes" ended $rc_file
"$uslc" tune --plant "$lag" --json --quiet > "$work/lag.json" 2> "$work/err"
rc_plant=$?
check "tune --plant ends (0 or 3)" ended $rc_plant
check "tune --plant and its printed case: same exit code" test $rc_plant -eq $rc_file
check "tune --plant and its printed case: same run" $py - "$work/lag.json" "$work/from-file.json" <<'PY'
import json, sys
a, b = (json.load(open(f)) for f in sys.argv[1:3])
assert a["history"] == b["history"] and a["best"] == b["best"], "different runs"
assert a["probe"]["experiments"] >= 1 and a["experiments_with_probe"] == a["experiments"] + a["probe"]["experiments"]
assert "probe" not in b
PY

# The summary: the learned gains in both forms, the standard one computed from the parallel one,
# and the margins on the plant model equal to uslc margins' for the same gains.
check "summary: gain forms and verified indicators" $py - "$work/lag.json" <<'PY'
import json, math, sys
j = json.load(open(sys.argv[1]))
s = j["summary"]
p, q = s["gains"]["parallel"], s["gains"]["standard"]
g = j["best"]["gains"]
assert [p[k] for k in ("kp", "ki", "kd", "n")] == [g[k] for k in ("kp", "ki", "kd", "n")], (p, g)
close = lambda a, b: abs(a - b) <= 1e-12 * abs(b)
assert q["kp"] == p["kp"] and close(q["ti"], p["kp"] / p["ki"]) and close(q["td"], p["kd"] / p["kp"]) and close(q["tf"], 1 / p["n"]), q
v = j["verification"]
assert s["verified"] == v["verified"] and s["overshoot"] == v["overshoot"] and s["rise_time"] == v["rise_time"]
assert s["settling_time"] == v["settling_time"] and s["peak_abs_u"] == v["peak_abs_u"]
assert s["margins_model"] == "plant model" and s["margins"]["stable"], s
assert set(s["margins"]) >= {"ms", "gain_margin", "phase_margin", "gain_crossover", "phase_crossover"}
PY
gains=$($py -c 'import json,sys; p=json.load(open(sys.argv[1]))["summary"]["gains"]["parallel"]; print(",".join(repr(p[k]) for k in ("kp","ki","kd","n")))' "$work/lag.json")
"$uslc" margins --plant "$lag" --pid "$gains" --json > "$work/margins.json"
check "summary: the margins are uslc margins' on the plant" $py - "$work/lag.json" "$work/margins.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["summary"]["margins"]
m = json.load(open(sys.argv[2]))
assert all(s[k] == m[k] for k in ("ms", "gain_margin", "phase_margin", "mt")), (s, m)
PY
# The verification: Ms estimated from its response and the margins on the model identified from
# it, present and finite, close to the plant model's (the same gains; tolerances of
# tests/test_safe_experiments.cpp).
check "verification: Ms from the response, margins on the identified model" $py - "$work/lag.json" <<'PY'
import json, math, sys
j = json.load(open(sys.argv[1]))
v, s = j["verification"], j["summary"]
truth = s["margins"]
assert v["verified"] and v["identified_model"] and v["margins_why_none"] == "", v
assert isinstance(v["ms_estimate"], float) and math.isfinite(v["ms_estimate"]) and v["ms_estimate_issue"] == "", v
m = v["margins"]
for key in ("ms", "gain_margin", "phase_margin", "gain_crossover", "phase_crossover", "delay_margin"):
    assert isinstance(m[key], float) and math.isfinite(m[key]), (key, m)
assert m["stable"]
assert abs(v["ms_estimate"] - truth["ms"]) <= 0.02 * truth["ms"], (v["ms_estimate"], truth["ms"])
assert abs(m["ms"] - truth["ms"]) <= 0.03 * truth["ms"], (m["ms"], truth["ms"])
assert abs(m["gain_margin"] - truth["gain_margin"]) <= 0.03 * truth["gain_margin"], (m, truth)
assert abs(m["phase_margin"] - truth["phase_margin"]) <= 2.0, (m, truth)
assert s["ms_estimate"] == v["ms_estimate"]
PY
"$uslc" tune --plant "$lag" --quiet > "$work/lag.out" 2> "$work/err"
check "text summary: Ms from the response and the identified model's margins" $py - "$work/lag.out" "$work/lag.json" <<'PY'
import json, sys
out = open(sys.argv[1]).read()
v = json.load(open(sys.argv[2]))["verification"]
m = v["margins"]
line = f"Ms from the verified response {v['ms_estimate']:.4g}; on the identified model GM={m['gain_margin']:.4g} PM={m['phase_margin']:.4g} deg Ms={m['ms']:.4g}"
assert line in out, (line, out)
PY
check "text summary: both forms named, 4 significant digits" $py - "$work/lag.out" "$work/lag.json" <<'PY'
import json, sys
out = open(sys.argv[1]).read()
p = json.load(open(sys.argv[2]))["summary"]["gains"]
assert f"parallel form, C = Kp + Ki/s + Kd s/(s/N + 1):" in out, out
assert f"Kp={p['parallel']['kp']:.4g} Ki={p['parallel']['ki']:.4g} Kd={p['parallel']['kd']:.4g} N={p['parallel']['n']:.4g} rad/s" in out, out
assert f"standard form, C = Kp (1 + 1/(Ti s) + Td s/(Tf s + 1)): Kp={p['standard']['kp']:.4g} Ti={p['standard']['ti']:.4g} s Td={p['standard']['td']:.4g} s Tf={p['standard']['tf']:.4g} s" in out, out
assert "margins on the plant model: Ms=" in out and "first experiment:" in out, out
PY

# The README's quick start, exactly (but for the folder): verified and the target met, exit 0;
# the report holds the derived case, which reads back.
"$uslc" tune --plant 'exp(-s)/(1+5*s)^2' --out "$work/sopdt" > "$work/quick.out" 2> "$work/err"
check "README quick start: exit 0" test $? -eq 0
check "README quick start: report and case.toml" test -s "$work/sopdt/index.html" -a -s "$work/sopdt/case.toml"
check "report: report.json and the page carry Ms and the identified model's margins" $py - "$work/sopdt" <<'PY'
import json, math, sys
folder = sys.argv[1]
v = json.load(open(folder + "/report.json"))["verification"]
assert math.isfinite(v["ms_estimate"]) and math.isfinite(v["margins"]["phase_margin"]), v
page = open(folder + "/index.html").read()
assert "Ms estimated from the verified response: " in page and "phase margin " in page, page
PY
"$uslc" tune "$work/sopdt/case.toml" --print-case > /dev/null 2>&1
check "case.toml: --print-case needs --plant (exit 2)" test $? -eq 2
"$uslc" tune --plant 'exp(-s)/(1+5*s)^2' --print-case > "$work/sopdt.toml"
check "case.toml is what --print-case prints" cmp -s "$work/sopdt.toml" "$work/sopdt/case.toml"

# The batch's integrating plant: the probe finds the ramp, and the tune runs to its end.
"$uslc" tune --plant '(s+6)^2/(s*(s+1)^2*(s+36))' --json --quiet > "$work/int.json" 2> "$work/err"
check "integrating plant: tune ends" ended $?
check "integrating plant: probed as integrating, Kv = 1" $py - "$work/int.json" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))["probe"]
assert p["integrating"] and abs(p["gain"] - 1) < 1e-2, p
PY

# An open-loop unstable plant (G2B's nominal): its open-loop steps diverge, a relay test gives
# the start, and the learned loop is verified within the spec.
g2b='(0.8*s^2+9.40*s+1.04)/(s^4+25.01*s^3+159.8*s^2+17.17*s-0.46)'
"$uslc" tune --plant "$g2b" --json --quiet > "$work/g2b.json" 2> "$work/err"
check "unstable plant: tuned (exit 0 or 3)" test $? -le 3
check "unstable plant: relay probe, verified loop within the spec" $py - "$work/g2b.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
p = j["probe"]
assert p["gain"] is None and p["relay"] is not None, p
assert abs(p["relay"]["phase_deg"] + 120) <= 15, p
assert j["verified"], j["verification"]
s = j["summary"]
assert s["overshoot"] <= 5 and s["margins"]["stable"] and s["margins"]["ms"] <= 1.6, s
assert j["experiments_with_probe"] == j["experiments"] + p["experiments"]
assert j["spec"]["met"] and j["spec"]["why"] == "" and j["spec"]["max_sensitivity"] == 1.6, j["spec"]
PY
# The spec's verdict says what missed: a plant whose learned loop overshoots past the spec's 5 %.
"$uslc" tune --plant '(s+1)/(s^2*(s+5))' > "$work/missed.txt" 2> /dev/null
check "spec missed: the summary says what" grep -q "^  spec: MISSED: overshoot [0-9.]* % > 5 %" "$work/missed.txt"

# Refusals: one line, exit 2, saying why.
refused() {  # NAME PATTERN ARGS...: exit 2 and stderr matching PATTERN
  local name=$1 pattern=$2
  shift 2
  "$uslc" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: says why" grep -q -- "$pattern" "$work/err"
}
refused "a plant no relay can hold" "cannot hold the plant about its operating point" tune --plant '-1/(s-1)'
refused "negative gain" "negate the plant's input or output" tune --plant '-1/(s+1)'
refused "--plant with a case file" "not both" tune cases/g1-paper.toml --plant "$lag"
refused "--u-min > --u-max" "must be below --u-max" tune --plant "$lag" --u-min 2 --u-max 1
refused "unknown spec" "unknown spec 'wild'" tune --plant "$lag" --spec wild
refused "--ts without discrete" "needs --mode discrete" tune --plant "$lag" --ts 0.01
refused "--ts too coarse" "ts <= T/10" tune --plant "$lag" --mode discrete --ts 5
refused "--spec with a case file" "--spec needs --plant or --plant-process without a case file" tune cases/g1-paper.toml --spec fast
refused "no case, no plant" "--plant TF or --plant-process CMD" tune
refused "amplitude outside the limits" "outside \[--u-min, --u-max\]" tune --plant "$lag" --amplitude 2 --u-max 1
refused "setpoint the limits cannot hold" "needs u = 1.8 at rest" tune --plant "0.5/(s+1)" --amplitude 0.9 --u-max 1
refused "plant that does not parse" "^uslc: error: --plant:" tune --plant 's+('
refused "--plant with --plant-process" "give one" tune --plant "$lag" --plant-process "cat"
refused "bounds that do not hold rest and setpoint" "must hold the plant at rest (0) and the setpoint" \
  tune --plant "$lag" --y-max 0.5
refused "a probe step past the output bound" "crossed an output bound after 4.016 s" \
  tune --plant "1/s" --y-max 2 --amplitude 0.5
refused "--y-max with a case file" "--y-max needs --plant" tune cases/g1-paper.toml --y-max 3
"$uslc" tune --plant "$lag" --y-min -0.2 --y-max 1.5 --print-case > "$work/bounds.toml" 2> "$work/err"
check "--y-min, --y-max: the case's [safety] bounds" $py -c '
import sys, tomllib
c = tomllib.load(open(sys.argv[1], "rb"))
assert c["safety"] == {"y_min": -0.2, "y_max": 1.5}, c.get("safety")
' "$work/bounds.toml"

# The flags land in the derived case.
"$uslc" tune --plant "$lag" --spec robust --max-overshoot 1 --max-sensitivity 1.3 --u-min -5 --u-max 5 \
  --amplitude 0.5 --mode discrete --ts 0.05 --print-case > "$work/flags.toml" 2> "$work/err"
check "flags: --print-case exits 0" test $? -eq 0
check "flags: in the derived case" $py - "$work/flags.toml" <<'PY'
import sys, tomllib
c = tomllib.load(open(sys.argv[1], "rb"))
assert c["target"]["overshoot"] == 0.01 and c["learning"]["max_sensitivity"] == 1.3, c
assert c["controller"]["u_min"] == -5 and c["controller"]["u_max"] == 5 and c["controller"]["mode"] == "discrete", c
assert c["experiment"]["amplitude"] == 0.5 and c["experiment"]["sample_time"] == 0.05, c
PY

# tune - reads the case from stdin: the same run as the file; errors name <stdin>.
"$uslc" tune cases/ah/ah-fopdt-t5.toml --json --quiet > "$work/file.json" 2> /dev/null
rc_file=$?
"$uslc" tune - --json --quiet < cases/ah/ah-fopdt-t5.toml > "$work/stdin.json" 2> /dev/null
check "tune -: same exit code as the file" test $? -eq $rc_file
check "tune -: same result as the file" cmp -s "$work/file.json" "$work/stdin.json"
printf '[plant]\ntransfer_function = "1/(s+1)"\n[controller]\nkp = "a"\n' > "$work/bad.toml"
refused "tune - with a bad case" "^uslc: error: <stdin>: " tune - < "$work/bad.toml"
"$uslc" tune - < "$work/bad.toml" > /dev/null 2> "$work/err"
check "tune -: stdin error names the key" grep -q "kp" "$work/err"
head -c 1100000 /dev/zero | tr '\0' '#' > "$work/huge.toml"
"$uslc" tune - < "$work/huge.toml" > /dev/null 2> "$work/err"
check "tune -: more than 1 MiB refused" test $? -eq 2
check "tune -: says the bound" grep -q "<stdin>: the case is longer than 1 MiB" "$work/err"

finish "tune --plant"

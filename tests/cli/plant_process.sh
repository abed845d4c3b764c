#!/usr/bin/env bash
# uslc tune --plant-process: the experiments run in an external program (docs/PROTOCOL.md).
# The example plant simulates the same G1 as the case, so the tune must equal the in-process
# one; a crashing peer gives a clear error and its transcript up to the crash.
uslc=$1
plant=$2
src=$3
source "$(dirname "$0")/common.sh"
cd "$src"
# G1 without the safety filter (docs/TUNING.md): its aborts are what the protocol checks test.
{ cat cases/g1-paper.toml; printf '\n[safety]\nfilter = false\n'; } > "$work/g1.toml"

"$uslc" tune "$work/g1.toml" --json --quiet > "$work/sim.json"
"$uslc" tune "$work/g1.toml" --json --quiet --plant-process "$plant --plant 8/(s^2+0.878*s+21.5)" \
  --out "$work/pp" > "$work/pp.json" 2> "$work/pp.err"
check "tune through a plant process exits 3, as the simulation (G1 ends without its target)" test $? -eq 3
# A protocol 2 peer is told the bounds and stops where the loop crosses one, as the simulation
# does: the same run, aborted experiments and the gains the tuner goes on from included.
check "same result as the simulation, aborts included" $py - "$work/sim.json" "$work/pp.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
assert a["aborted"] > 0, "no experiment aborted: the check would prove nothing"
# The summary's margins are on the plant model in the simulation, on the identified model or
# none through a peer (checked below): every other key is the tuner's.
a.pop("summary"), b.pop("summary")
assert a == b
PY
check "protocol 2: no warning" bash -c "! grep -q 'cannot stop an experiment' '$work/pp.err'"
# A version 1 peer cannot be stopped: the same run up to the first abort, where its whole reply
# comes back, marked unsafe, not aborted; uslc says so once.
"$uslc" tune "$work/g1.toml" --json --quiet --plant-process "$plant --protocol 1" \
  > "$work/v1.json" 2> "$work/v1.err"
check "protocol 1 peer: the tune ends" ended $?
check "protocol 1 peer: one warning" test "$(grep -c 'speaks protocol 1: it cannot stop an experiment at a safety bound' "$work/v1.err")" -eq 1
check "protocol 1 peer: same as the simulation up to the first abort" $py - "$work/sim.json" "$work/v1.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
first = next(i for i, h in enumerate(a["history"]) if h["aborted"])
assert [h["cost"] for h in a["history"][:first]] == [h["cost"] for h in b["history"][:first]]
assert not any(h["aborted"] for h in b["history"])
assert b["history"][first]["unsafe"] and b["history"][first]["gains"] == a["history"][first]["gains"]
PY
"$uslc" tune "$work/g1.toml" --quiet --plant-process "$plant --lie-after 2" > /dev/null 2> "$work/lie.err"
check "a peer whose abort crossed no bound: exit 2" test $? -eq 2
check "a peer whose abort crossed no bound: the peer lied" grep -q 'experiment 3: it says "aborted".*the peer lied' "$work/lie.err"
check "transcript: one request and one reply per experiment" $py - "$work/pp/plant-transcript.jsonl" "$work/pp.json" <<'PY'
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1])]
n = json.load(open(sys.argv[2]))["experiments"]
assert len(lines) >= 2 * n, (len(lines), n)
PY
check "summary through a plant process: the margins on the identified model, never the case's plant" $py - "$work/pp.json" "$work/sim.json" <<'PY'
import json, sys
j, sim = (json.load(open(p)) for p in sys.argv[1:3])
s, v = j["summary"], j["verification"]
assert v["identified_model"] and s["margins_model"] == "identified model", s
assert s["margins"] == v["margins"] and s["margins"]["stable"], s
# the same verified response as the simulation's, so the same fit; the simulation's summary is
# on the plant model
assert v == sim["verification"] and sim["summary"]["margins_model"] == "plant model"
PY
check "report without a model: no cost surface" test ! -e "$work/pp/surface.svg" -a -e "$work/pp/index.html"

"$uslc" tune "$work/g1.toml" --quiet --plant-process "$plant --crash-after 3" --out "$work/crash" \
  > /dev/null 2> "$work/crash.err"
check "crashing peer: exit 2" test $? -eq 2
check "crashing peer: message names it" grep -q "exited with status 3 before answering experiment 4" "$work/crash.err"
check "crashing peer: transcript kept" test "$(grep -c . "$work/crash/plant-transcript.jsonl")" -ge 6

"$uslc" tune cases/morphing.toml --quiet --plant-process "$plant" > /dev/null 2> "$work/morph.err"
check "morphing with a plant process: exit 2" test $? -eq 2
check "morphing with a plant process: message" grep -q "needs a simulated plant" "$work/morph.err"

"$uslc" tune "$work/g1.toml" --quiet --plant-process "   " > /dev/null 2> "$work/empty.err"
check "empty plant process: exit 2" test $? -eq 2

# --plant-process without a case file: the case is derived from open-loop steps run in the peer,
# as --plant derives it from the same steps simulated: the same case (but for its nominal [plant],
# the model fitted to that step), the same run, the report with both transcripts and case.toml.
sopdt='exp(-s)/(1+5*s)^2'
"$uslc" tune --plant "$sopdt" --print-case > "$work/sim-case.toml" 2> /dev/null
"$uslc" tune --plant-process "$plant --plant $sopdt" --print-case > "$work/pp-case.toml" 2> "$work/ppc.err"
check "process probe: --print-case exits 0" test $? -eq 0
check "process probe: the case of --plant, [plant] the fitted model" $py - "$work/sim-case.toml" "$work/pp-case.toml" <<'PY'
import sys, tomllib
a, b = (tomllib.load(open(f, "rb")) for f in sys.argv[1:3])
for table in ("controller", "experiment", "target", "learning"):
    assert a[table] == b[table], (table, a[table], b[table])
assert "model fitted to that step" in b["description"], b["description"]
assert b["plant"]["transfer_function"].startswith("exp(-1.000"), b["plant"]
PY
"$uslc" tune --plant "$sopdt" --json --quiet > "$work/sim-plant.json" 2> /dev/null
rc_sim=$?
"$uslc" tune --plant-process "$plant --plant $sopdt" --json --quiet --out "$work/probe" > "$work/pp-plant.json" 2> "$work/ppp.err"
check "process probe: the exit code of --plant" test $? -eq $rc_sim
check "process probe: the run of --plant" $py - "$work/sim-plant.json" "$work/pp-plant.json" <<'PY'
import json, sys
a, b = (json.load(open(f)) for f in sys.argv[1:3])
assert a["history"] == b["history"] and a["best"] == b["best"], "different runs"
assert a["probe"] == b["probe"] and a["experiments_with_probe"] == b["experiments_with_probe"]
PY
check "process probe: report, case and both transcripts" test -s "$work/probe/index.html" -a \
  -s "$work/probe/case.toml" -a -s "$work/probe/probe-transcript.jsonl" -a -s "$work/probe/plant-transcript.jsonl"
"$uslc" tune --plant-process "$plant --plant $sopdt --crash-after 2" --quiet --out "$work/probe-crash" \
  > /dev/null 2> "$work/probe-crash.err"
check "process probe: a peer crash in the probe exits 2" test $? -eq 2
check "process probe: says where the probe's transcript is" grep -q "the probe's transcript is in" "$work/probe-crash.err"
check "process probe: that transcript is kept" test -s "$work/probe-crash/probe-transcript.jsonl"
"$uslc" tune --plant-process "$plant --plant $sopdt --crash-after 6" --quiet --out "$work/tune-crash" \
  > /dev/null 2> "$work/tune-crash.err"
check "process probe: a crash in the tune keeps both transcripts and the case" test -s \
  "$work/tune-crash/probe-transcript.jsonl" -a -s "$work/tune-crash/plant-transcript.jsonl" -a -s "$work/tune-crash/case.toml"
"$uslc" tune --plant-process "$plant" --resume "$work/tune-crash" > /dev/null 2> "$work/resume.err"
check "process probe: --resume without the case: exit 2" test $? -eq 2
check "process probe: --resume names the case to give" grep -q "case.toml" "$work/resume.err"
# An open-loop unstable plant: the relay tests run in the peer (its hello names "relay"), and
# give exactly --plant's run; a protocol 1 peer offers none, and the plant is refused.
g2b='(0.8*s^2+9.40*s+1.04)/(s^4+25.01*s^3+159.8*s^2+17.17*s-0.46)'
"$uslc" tune --plant-process "$plant --plant $g2b" --json --quiet > "$work/g2b-process.json" 2> /dev/null
check "process probe: an open-loop unstable plant is tuned by relay tests in the peer" test $? -le 3
"$uslc" tune --plant "$g2b" --json --quiet > "$work/g2b-plant.json" 2> /dev/null
check "process probe: its relay tests and tune are --plant's" $py - "$work/g2b-process.json" "$work/g2b-plant.json" <<'PY'
import json, sys
a, b = (json.load(open(f)) for f in sys.argv[1:3])
assert a["probe"]["relay"] is not None and a["probe"] == b["probe"], (a["probe"], b["probe"])
assert a["best"]["gains"] == b["best"]["gains"] and a["experiments"] == b["experiments"]
PY
"$uslc" tune --plant-process "$plant --plant 1/(s-1) --protocol 1" --quiet > /dev/null 2> "$work/unstable.err"
check "process probe: an unstable plant behind a peer without relay tests is refused (exit 2)" test $? -eq 2
check "process probe: says why" grep -q "open-loop unstable plant needs a closed-loop start.*runs no relay tests" "$work/unstable.err"
"$uslc" tune --plant-process "$plant --plant 1/s" --y-max 2 --amplitude 0.5 --quiet > /dev/null 2> "$work/bound.err"
check "process probe: the peer stops a step at --y-max, and the probe refuses (exit 2)" test $? -eq 2
check "process probe: says where" grep -q "crossed an output bound after 4.016 s" "$work/bound.err"

finish "plant-process CLI"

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

finish "plant-process CLI"

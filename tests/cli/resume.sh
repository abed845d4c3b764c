#!/usr/bin/env bash
# uslc tune --plant-process --resume: a run through the example peer that crashes after 3
# experiments, resumed (twice, the second resume crashing again), ends as the uninterrupted run
# does, and no answered experiment runs again; a record that is missing, of another case or
# not a transcript is refused with exit 2.
uslc=$1
plant=$2
src=$3
source "$(dirname "$0")/common.sh"
cd "$src"
case=cases/g1-paper.toml

"$uslc" tune $case --json --quiet --plant-process "$plant" --out "$work/full" > "$work/full.json"
check "uninterrupted run ends" ended $?

"$uslc" tune $case --quiet --plant-process "$plant --crash-after 3" --out "$work/run" \
  > /dev/null 2> "$work/crash.err"
check "crash after 3: exit 2" test $? -eq 2
cp "$work/run/plant-transcript.jsonl" "$work/first.jsonl"
# Resumed into the same folder; the peer crashes 2 experiments later (after experiment 5).
"$uslc" tune $case --quiet --plant-process "$plant --crash-after 2" --resume "$work/run" \
  --out "$work/run" > /dev/null 2> "$work/crash2.err"
check "resumed run crashing again: exit 2" test $? -eq 2
check "it crashed at experiment 6" grep -q "before answering experiment 6" "$work/crash2.err"
cp "$work/run/plant-transcript.jsonl" "$work/second.jsonl"
"$uslc" tune $case --json --plant-process "$plant" --resume "$work/run" --out "$work/run" \
  > "$work/resumed.json" 2> "$work/resumed.err"
check "resumed run ends" ended $?
check "the result equals the uninterrupted run's" $py - "$work/full.json" "$work/resumed.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for key in ("best", "experiments", "verification", "unsafe", "aborted", "stop_reason"):
    assert a[key] == b[key], (key, a[key], b[key])
# every cycle, bit for bit, but for which were replayed from the record
for h in a["history"] + b["history"]:
    h.pop("replayed")
assert a == b
PY
# The record held 5 answered experiments (3, then 2 more): the first 5 cycles were served from
# it, the rest ran in the peer; --json, report.json and the per-cycle lines say which.
check "the replayed cycles are marked, in --json, report.json and the per-cycle lines" $py - \
  "$work/full.json" "$work/resumed.json" "$work/run/report.json" "$work/resumed.err" <<'PY'
import json, re, sys
full, resumed, report = (json.load(open(p)) for p in sys.argv[1:4])
assert not any(h["replayed"] for h in full["history"])
flags = [h["replayed"] for h in resumed["history"]]
assert len(flags) > 5 and flags == [True] * 5 + [False] * (len(flags) - 5), flags
assert [h["replayed"] for h in report["history"]] == flags
lines = [l for l in open(sys.argv[4]) if l.startswith("cycle ")]
assert len(lines) == len(flags), lines
assert [l.rstrip().endswith("replayed from the record") for l in lines] == flags, lines
PY
check "transcript: the old lines, then the new; every id answered once" $py - "$work/first.jsonl" \
  "$work/second.jsonl" "$work/run/plant-transcript.jsonl" "$work/full.json" <<'PY'
import json, sys
first, second, final = ([l for l in open(p)] for p in sys.argv[1:4])
n = json.load(open(sys.argv[4]))["experiments"]
assert second[:len(first)] == first and final[:len(second)] == second
entries = [json.loads(l) for l in final]
sessions = sum(1 for e in entries if "started" in e)
assert sessions == 3, sessions
answered = [e["received"]["id"] for e in entries
            if "received" in e and e["received"].get("type") == "response"]
assert answered == list(range(1, n + 1)), answered
PY

# A complete record, verification included, replays whole: the peer is never asked (it would
# crash at its first experiment) and the result is the same.
"$uslc" tune $case --json --quiet --plant-process "$plant --crash-after 0" --resume "$work/full" \
  > "$work/replayed.json" 2> /dev/null
check "a complete record replays whole: the run ends" ended $?
check "a complete record replays whole: the same result, every cycle replayed" $py - \
  "$work/full.json" "$work/replayed.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
assert all(h.pop("replayed") for h in b["history"]) and not any(h.pop("replayed") for h in a["history"])
assert a == b
PY

# Refusals: exit 2 and a message that names the problem.
refused() {  # NAME EXPECTED-TEXT ARGS...
  local name=$1 text=$2
  shift 2
  "$uslc" tune "$@" > /dev/null 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: message" grep -qF -- "$text" "$work/err"
}
refused "missing record" "plant-transcript.jsonl: cannot read the transcript" \
  $case --quiet --plant-process "$plant" --resume "$work/nothing"
sed 's/^kp = 90.0/kp = 80.0/' $case > "$work/other.toml"
mkdir -p "$work/again" && cp "$work/first.jsonl" "$work/again/plant-transcript.jsonl"
refused "another case" "experiment 1 of this run differs from the record: its gains" \
  "$work/other.toml" --quiet --plant-process "$plant" --resume "$work/again" --out "$work/again"
check "another case: the record is kept" cmp "$work/first.jsonl" "$work/again/plant-transcript.jsonl"
check "another case: nothing ran" test "$(grep -c '"started"' "$work/again/plant-transcript.jsonl")" -eq 1
mkdir -p "$work/garbage"
{ head -n 3 "$work/first.jsonl"; echo 'this is no transcript'; tail -n +4 "$work/first.jsonl"; } \
  > "$work/garbage/plant-transcript.jsonl"
refused "garbage line" "plant-transcript.jsonl:4: not a transcript entry" \
  $case --quiet --plant-process "$plant" --resume "$work/garbage"
refused "simulated case" "--resume needs --plant-process" $case --quiet --resume "$work/run"

finish "resume CLI"

#!/usr/bin/env bash
# Hostile names and paths run nothing; outputs are written safely and whole or not at all; an
# interrupted or failed run leaves no temporary folder, keeps the plant transcript and leaves the
# rig on the best safe gains (docs/SECURITY.md lists these cases).
uslc=$1
plant=$2
src=$3
source "$(dirname "$0")/common.sh"
[ -n "${KEEP_WORK:-}" ] && trap "echo kept $work" EXIT
cd "$src"

expect_error() {  # NAME PATTERN ARGS...: exit 2, one line on stderr naming the problem
  local name=$1 pattern=$2
  shift 2
  "$uslc" "$@" > "$work/stdout" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -- "$pattern" "$work/err"
}
no_temporaries() {  # DIR: no mkstemp/mkdtemp leftovers anywhere below
  test -z "$(find "$1" -name '*.tmp*' -o -name '*.old.*' 2>/dev/null)"
}

# --- 1. No shell: a hostile case name and --out path ---------------------------------------
pwn="$work/pwn"
mkdir -p "$pwn"
$py - cases/g2b.toml "$work/evil.toml" "$pwn" <<'PY'
import re, sys
src, dst, pwn = sys.argv[1:4]
name = (f"evil' \"q\" `touch {pwn}/bq` $(touch {pwn}/dollar) <script>alert(1)</script> & it''s\n"
        f"system \"touch {pwn}/sys\"\nset output '{pwn}/out'\r\n! touch {pwn}/bang")
toml = open(src).read()
escaped = name.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\r", "\\r")
toml = re.sub(r'^name = ".*"$', lambda m: 'name = "' + escaped + '"', toml, count=1, flags=re.M)
open(dst, "w").write(toml)
PY
out="$work/o ut'; touch $pwn/semi; '\$(touch $pwn/sub)\`touch $pwn/tick\`<script>"$'\n'"x"
"$uslc" tune "$work/evil.toml" --quiet --out "$out" > /dev/null 2> "$work/evil.err"
check "hostile name and --out: ran to its end (exit 0 or 3)" ended $?
check "hostile name and --out: no command ran" test -z "$(ls -A "$pwn")"
check "hostile --out: the report is at that very path" test -s "$out/index.html" -a -s "$out/responses.svg"
check "hostile name: literal text in HTML and SVG" $py - "$out" <<'PY'
import sys, xml.dom.minidom
d = sys.argv[1]
html = open(d + "/index.html").read()
assert "<script>" not in html
assert "<h1>evil&#39; &quot;q&quot; `touch " in html, html[:600]
assert "&lt;script&gt;alert(1)&lt;/script&gt; &amp; it&#39;&#39;s" in html
for f in ["responses", "cost", "delta", "gains", "surface"]:
    svg = open(f"{d}/{f}.svg").read()
    xml.dom.minidom.parseString(svg)  # well-formed: nothing broke out of its text
    assert "<script>" not in svg, f
    assert "evil' \"q\" `touch " in svg and "&lt;script>alert(1)&lt;/script> &amp; it''s" in svg, f
    assert 'system "touch ' in svg, f  # the newline became a space inside the title
PY
check "hostile --out: nothing beside the report" test "$(ls -A "$work" | grep -c '^o ut')" -eq 1
no_temporaries "$work"; check "hostile --out: no temporaries" test $? -eq 0

# --- 2. Files written safely ----------------------------------------------------------------
expect_error "--csv /dev/full" "No space left on device" step --plant "1/(s+1)" --csv /dev/full
check "--csv /dev/full: still a device" test -c /dev/full
mkfifo "$work/fifo"
(cat "$work/fifo" > "$work/fifo.got") &
"$uslc" step --plant "1/(s+1)" --csv "$work/fifo" > /dev/null
check "--csv FIFO: exit 0" test $? -eq 0
wait
check "--csv FIFO: written through" test "$(head -1 "$work/fifo.got")" = "t,r,y,u"
check "--csv FIFO: still a FIFO" test -p "$work/fifo"
echo "precious" > "$work/victim"
ln -s victim "$work/link.csv"
"$uslc" step --plant "1/(s+1)" --csv "$work/link.csv" > /dev/null
check "--csv symlink: still a symlink" test -L "$work/link.csv"
check "--csv symlink: written through to its target" test "$(head -1 "$work/victim")" = "t,r,y,u"
"$uslc" step --plant "1/(s+1)" --csv /dev/stdout > "$work/stdout.csv"
check "--csv /dev/stdout: the samples on stdout" grep -q "^t,r,y,u$" "$work/stdout.csv"
echo "precious" > "$work/victim2"
mkdir -p "$work/planted"
for f in step.csv.tmp .step.csv.tmp step.csv.tmp-new; do ln -s ../victim2 "$work/planted/$f"; done
"$uslc" step --plant "1/(s+1)" --csv "$work/planted/step.csv" > /dev/null
check "symlinks planted at fixed temporary names: not followed" test "$(cat "$work/victim2")" = "precious"
rm -r "$work/planted"
expect_error "--csv into a missing folder" "does not exist" step --plant "1/(s+1)" --csv "$work/no/such/x.csv"
expect_error "--csv a folder" "is a folder" step --plant "1/(s+1)" --csv "$work"

expect_error "dataset --out X --expert-log X" "are the same file" dataset --plants 1 --out "$work/d.csv" \
  --expert-log "$work/./d.csv"
check "dataset --out X --expert-log X: nothing written" test ! -e "$work/d.csv"
"$uslc" dataset --plants 2 --seed 3 --out "$work/data.csv" > /dev/null 2>&1
cp "$work/data.csv" "$work/data.before"
ln -s data.csv "$work/data-link.csv"
for target in "$work/data.csv" "$work/./data.csv" "$work/data-link.csv"; do
  expect_error "train --out over --data ($target)" "would overwrite the input --data" train --data "$work/data.csv" \
    --out "$target" --epochs 1
done
check "train --out over --data: the dataset is untouched" cmp -s "$work/data.csv" "$work/data.before"

# --- 3. Whole or nothing ----------------------------------------------------------------------
# A short case that ends without its target (exit 3): what is checked is the files.
"$uslc" tune cases/ah/ah-sopdt-t0.1.toml --quiet --out "$work/rep" > /dev/null 2>&1  # an earlier report
echo stale > "$work/rep/stale-from-an-earlier-run.csv"
echo stale > "$work/rep/responses/experiment-9999.csv"
ln -s ../victim "$work/rep/responses.svg.tmp"
"$uslc" tune cases/ah/ah-sopdt-t0.1.toml --quiet --out "$work/rep" > /dev/null 2>&1
check "tune --out over an earlier report: exit 3 (the case ends without its target)" test $? -eq 3
check "earlier report replaced whole" test ! -e "$work/rep/stale-from-an-earlier-run.csv" \
  -a ! -e "$work/rep/responses/experiment-9999.csv" -a ! -e "$work/rep/responses.svg.tmp"
check "the planted symlink's target untouched" test "$(head -1 "$work/victim")" = "t,r,y,u"
no_temporaries "$work"; check "no temporaries after a replaced report" test $? -eq 0

mkdir -p "$work/home"
echo "years of work" > "$work/home/thesis.tex"
expect_error "tune --out a folder of other files" "is a folder of other files" tune cases/g1-paper.toml \
  --out "$work/home"
check "tune --out a folder of other files: kept" test "$(ls -A "$work/home")" = "thesis.tex"
echo "a file" > "$work/afile"
expect_error "tune --out a regular file" "exists and is not a folder" tune cases/g1-paper.toml --out "$work/afile"
check "tune --out a file: refused before the first experiment" test ! -s "$work/stdout"
expect_error "tune --out below a file" "cannot create" tune cases/g1-paper.toml --out "$work/afile/report"
expect_error "tune --out a device" "is not a folder" tune cases/g1-paper.toml --out /dev/null
mkdir -p "$work/holds"
cp cases/g1-paper.toml "$work/holds/case.toml"
expect_error "tune --out holding the case file" "holds the case file" tune "$work/holds/case.toml" --out "$work/holds"
check "tune --out holding the case: the case is kept" test -s "$work/holds/case.toml"

# A failing report (a model that cannot be read) leaves nothing behind.
echo '{"format": "uslc-policy"' > "$work/bad-policy.json"
"$uslc" tune cases/g1-paper.toml --quiet --policy "$work/bad-policy.json" --out "$work/failed" > /dev/null 2>&1
check "failed tune: no report folder" test ! -e "$work/failed"
no_temporaries "$work"; check "failed tune: no temporaries" test $? -eq 0

# SIGINT in a long simulated run (reproduce): the temporary folders go, nothing is written.
"$uslc" reproduce --cases g1-paper,g2a,g2b --seeds 3 --out "$work/repro" --quiet > /dev/null 2> "$work/int.err" &
pid=$!
sleep 1.5
kill -INT $pid
wait $pid
check "reproduce under SIGINT: exit 2" test $? -eq 2
check "reproduce under SIGINT: says so" grep -q "interrupted by SIGINT" "$work/int.err"
check "reproduce under SIGINT: nothing written" test ! -e "$work/repro"
no_temporaries "$work"; check "reproduce under SIGINT: no temporaries" test $? -eq 0

# --- plant processes: the transcript on every outcome, the rig left on the best safe gains ---
"$uslc" tune cases/g1-paper.toml --json --quiet > "$work/sim.json"
safe_gains_ok() {  # BYE_LOG EXPERIMENTS_DONE: the one bye names the best accepted gains so far
  $py - "$work/sim.json" "$1" "$2" <<'PY'
import json, sys
history = json.load(open(sys.argv[1]))["history"][: int(sys.argv[3])]
best = [h["gains"] for h in history if h["accepted"] and not h["diverged"]][-1]
byes = [json.loads(l) for l in open(sys.argv[2])]
assert len(byes) == 1, byes
g = byes[0]["gains"]
assert [g[k] for k in ("kp", "ki", "kd", "n")] == [best[k] for k in ("kp", "ki", "kd", "n")], (g, best)
PY
}
only_transcript() {  # DIR: the folder holds the transcript alone
  test "$(ls -A "$1")" = "plant-transcript.jsonl" && test "$(grep -c . "$1/plant-transcript.jsonl")" -ge 4
}

"$uslc" tune cases/g1-paper.toml --quiet --plant-process "$plant --slow-after 3 --delay 1.5 --bye-log $work/bye-term.jsonl" \
  --out "$work/term" > /dev/null 2> "$work/term.err" &
pid=$!
for _ in $(seq 200); do
  n=$(cat "$work"/.term.tmp.*/plant-transcript.jsonl 2>/dev/null | grep -c '"type":"experiment"')
  [ "${n:-0}" -ge 4 ] && break
  sleep 0.05
done
kill -TERM $pid
wait $pid
check "SIGTERM during a plant experiment: exit 2" test $? -eq 2
check "SIGTERM: one line naming it and the transcript" grep -q "interrupted by SIGTERM.*plant transcript is in" "$work/term.err"
check "SIGTERM: --out holds the transcript alone" only_transcript "$work/term"
check "SIGTERM: the rig left on the best safe gains" safe_gains_ok "$work/bye-term.jsonl" 3
check "SIGTERM: the bye is in the transcript" grep -q '"sent":{"gains"' "$work/term/plant-transcript.jsonl"

"$uslc" tune cases/g1-paper.toml --quiet --plant-timeout 0.5 \
  --plant-process "$plant --slow-after 2 --delay 1.2 --bye-log $work/bye-timeout.jsonl" --out "$work/timeout" \
  > /dev/null 2> "$work/timeout.err"
check "peer timeout: exit 2" test $? -eq 2
check "peer timeout: message" grep -q "did not answer experiment 3 within 0.5 s" "$work/timeout.err"
check "peer timeout: --out holds the transcript alone" only_transcript "$work/timeout"
check "peer timeout: the rig left on the best safe gains" safe_gains_ok "$work/bye-timeout.jsonl" 2

"$uslc" tune cases/g1-paper.toml --quiet --plant-process "$plant --error-after 5 --bye-log $work/bye-error.jsonl" \
  --out "$work/error" > /dev/null 2> "$work/error.err"
check "peer error: exit 2" test $? -eq 2
check "peer error: message" grep -q "reported an error for experiment 6: sensor offline" "$work/error.err"
check "peer error: --out holds the transcript alone" only_transcript "$work/error"
check "peer error: the rig left on the best safe gains" safe_gains_ok "$work/bye-error.jsonl" 5

"$uslc" tune cases/g1-paper.toml --quiet --plant-process "$plant --bye-log $work/bye-done.jsonl" --out "$work/done" \
  > /dev/null 2>&1
check "plant process to the end: the report with its transcript" test -s "$work/done/index.html" -a -s "$work/done/plant-transcript.jsonl"
n=$($py -c "import json; print(json.load(open('$work/sim.json'))['experiments'])")
check "plant process to the end: left on the learned gains" safe_gains_ok "$work/bye-done.jsonl" "$n"
no_temporaries "$work"; check "plant processes: no temporaries" test $? -eq 0

finish "hardening (shell, files, whole or nothing)"

#!/usr/bin/env bash
# Inputs from outside held to their contract (docs/SECURITY.md, "Input validation"): every bad input ends in
# one line on stderr, exit 2 and nothing written; the good input beside it still works.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"
cd "$src"

# expect_refused NAME PATTERN ARGS...: exit 2 within 20 s, one line naming PATTERN, no stdout.
expect_refused() {
  local name=$1 pattern=$2
  shift 2
  timeout 20 "$uslc" "$@" > "$work/out" 2> "$work/err"
  local rc=$?
  check "$name: exit 2" test $rc -eq 2
  check "$name: one line" test "$(wc -l < "$work/err")" -eq 1
  check "$name: message" grep -q -F -- "$pattern" "$work/err"
  check "$name: nothing on stdout" test ! -s "$work/out"
  [ "$rc" -eq 2 ] && [ "$(wc -l < "$work/err")" -eq 1 ] || { echo "  got rc $rc:"; head -c 400 "$work/err"; }
}
# expect_ok NAME ARGS...: exit 0.
expect_ok() {
  local name=$1
  shift
  timeout 60 "$uslc" "$@" > "$work/ok.out" 2> "$work/ok.err"
  local rc=$?
  check "$name: exit 0" test $rc -eq 0
  [ "$rc" -eq 0 ] || head -c 400 "$work/ok.err"
}
# expect_ended NAME ARGS...: a tune that ran to its end (exit 0 or 3, not an error).
expect_ended() {
  local name=$1
  shift
  timeout 60 "$uslc" "$@" > "$work/ok.out" 2> "$work/ok.err"
  local rc=$?
  check "$name: ran to its end" ended $rc
  ended "$rc" || head -c 400 "$work/ok.err"
}

# --- zero plants -------------------------------------------------------------------------------
for zero in "0" "0*s" "s-s" "0/(s+1)"; do
  expect_refused "step zero plant $zero" "is zero" step --plant "$zero"
  expect_refused "step open-loop zero plant $zero" "is zero" step --plant "$zero" --open-loop
done
expect_ok "step static gain open loop" step --plant 2 --open-loop --json
check "static gain: steady state 2" $py -c "import json,sys; j=json.load(open('$work/ok.out')); assert abs(j['standard']['steady_state']-2)<1e-12, j"
sed 's|^transfer_function = .*|transfer_function = "s-s"|' cases/g1-paper.toml > "$work/zero.toml"
expect_refused "case zero plant" "[plant] transfer_function: \"s-s\" is zero" tune "$work/zero.toml"
sed 's|transfer_function = "(0.069|transfer_function = "0*(0.069|' cases/morphing.toml > "$work/zero-morph.toml"
expect_refused "morphing zero plant" "[morphing] schedule[0] transfer_function" tune "$work/zero-morph.toml"

# --- deep and long expressions ------------------------------------------------------------------
deep=$($py -c "print('('*10000 + '1/(s+1)' + ')'*10000)")
expect_refused "step 10000 parentheses" "more than 20000" step --plant "$deep"
deep_short=$($py -c "print('('*3000 + '1/(s+1)' + ')'*3000)")
expect_refused "step 3000 parentheses" "nested more than 100 levels" step --plant "$deep_short"
sed "s|^transfer_function = .*|transfer_function = \"$deep\"|" cases/g1-paper.toml > "$work/deep.toml"
expect_refused "tune 10000 parentheses" "more than 20000" tune "$work/deep.toml"
check "tune 10000 parentheses: message cut" test "$(wc -c < "$work/err")" -lt 400
expect_ok "step 50 parentheses" step --plant "$($py -c "print('('*50 + '1/(s+1)' + ')'*50)")"

# --- output limits in continuous mode (hung at 100 % CPU) --------------------------------------
for aw in none clamping back-calculation; do
  for mode in continuous discrete; do
    sed "s|^mode = \"continuous\"|mode = \"$mode\"\nu_min = -1000.0\nu_max = 1000.0\nanti_windup = \"$aw\"|" \
      cases/g1-paper.toml > "$work/limits.toml"
    # The analog loop with limits is an ODE (~20 ms per experiment): no model proposals here,
    # which simulate hundreds of candidates each (test_step_experiment covers their gains).
    sed -i 's/^cycles = 100/cycles = 6\nmodel_proposals = 0/' "$work/limits.toml"
    start=$(date +%s)
    timeout 60 "$uslc" tune "$work/limits.toml" --json --quiet > "$work/limits.json" 2> "$work/err"
    rc=$?
    check "limits $mode $aw: ran to its end within 60 s" ended $rc
    check "limits $mode $aw: a finite result" $py -c "import json,math; j=json.load(open('$work/limits.json')); assert math.isfinite(j['best']['cost'])"
    echo "     ($(( $(date +%s) - start )) s)"
  done
done

# --- sizes ----------------------------------------------------------------------------------------
expect_refused "dataset huge plants" "--plants must be in [1, 100000000], got 1000000000000" dataset --plants 1000000000000 --out "$work/x.csv"
expect_refused "dataset plants x rows" "more than 100000000" dataset --plants 10000000 --rows-per-plant 100 --out "$work/x.csv"
check "dataset: nothing written" test ! -e "$work/x.csv"
"$uslc" dataset --plants 3 --seed 3 --rows-per-plant 4 --augment 1 --quiet --out "$work/ds.csv" > /dev/null
expect_refused "train huge hidden" "parameters, more than 16000000" train --data "$work/ds.csv" --out "$work/m.json" --hidden 65536,65536
expect_refused "train hidden beyond 65536" "--hidden: a width of 1e+300 is more than 65536" train --data "$work/ds.csv" --out "$work/m.json" --hidden 1e300
check "train: nothing written" test ! -e "$work/m.json"

# --- non-finite responses are "diverged", never nan % -------------------------------------------
"$uslc" step --plant "1/(s-1)" --pid 0.1,0,0 --duration 30 > "$work/div.txt" 2> "$work/div.err"
check "diverged step: exit 0" test $? -eq 0
check "diverged step: says diverged" grep -q "diverged" "$work/div.txt"
check "diverged step: no nan" bash -c "! grep -qi nan '$work/div.txt'"
"$uslc" step --plant "s/(s+1)^2" --open-loop > "$work/zero-final.txt"
check "final value 0: no nan %" bash -c "! grep -qi 'nan' '$work/zero-final.txt'"
"$uslc" step --plant "1/(s-1)" --pid 0.1,0,0 --duration 30 --json > "$work/div.json" 2> /dev/null
check "diverged step json: valid, diverged, no NaN" $py -c "
import json; j = json.load(open('$work/div.json'), parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
assert j['diverged'] is True and j['standard']['overshoot'] is None, j"

# --- accuracy of the sampled model ----------------------------------------------------------------
expect_refused "step 1e20/(s+1e20) open loop" "loses accuracy" step --plant "1e20/(s+1e20)" --open-loop
expect_refused "step 1e20/(s+1e20) closed loop" "loses accuracy" step --plant "1e20/(s+1e20)"
expect_ok "step 1e3/(s+1e3) open loop" step --plant "1e3/(s+1e3)" --open-loop --json
check "1e3/(s+1e3) ends at 1" $py -c "import json; j=json.load(open('$work/ok.out')); assert abs(j['paper']['error']) < 1e-9, j"

# --- nonlinear f: no side effects -------------------------------------------------------------------
sed 's|f = "-9.81\*sin(x1) - 0.5\*x2"|f = "x1=5"|' cases/pendulum.toml > "$work/assign.toml"
expect_refused "nonlinear assignment" "assignment '=' at position 2" tune "$work/assign.toml"

# --- the plant process ------------------------------------------------------------------------------
# (peers of protocol 2: a version 1 peer adds the warning that it cannot abort)
expect_refused "plant-process empty" "--plant-process: no program given" tune cases/g1-paper.toml --plant-process ""
cat > "$work/many.py" <<'PY'
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m["type"] == "hello":
        print(json.dumps({"type": "hello", "protocol": 2, "name": "many"}), flush=True)
    elif m["type"] == "experiment":
        n = 3_000_000
        sys.stdout.write('{"type":"response","id":%d,"t":[' % m["id"])
        sys.stdout.write(",".join("0" for _ in range(n)))
        try:
            sys.stdout.write("]}\n")
            sys.stdout.flush()
        except BrokenPipeError:  # uslc stopped reading: the expected end
            sys.exit(0)
    else:
        break
PY
expect_refused "plant-process 3 million samples" "sent a line longer than 833728 bytes while answering experiment 1" tune cases/g1-paper.toml --quiet --plant-process "$py $work/many.py"
cat > "$work/one.py" <<'PY'
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m["type"] == "hello":
        print(json.dumps({"type": "hello", "protocol": 2, "name": "one"}), flush=True)
    elif m["type"] == "experiment":
        print(json.dumps({"type": "response", "id": m["id"], "t": [0.0], "y": [0.0], "u": [1.0]}), flush=True)
    else:
        break
PY
sed 's/^cycles = 100/cycles = 3/' cases/g1-paper.toml > "$work/three.toml"
expect_refused "plant-process one sample" "1 sample: at least 2 are needed" tune "$work/three.toml" --quiet --json --plant-process "$py $work/one.py"

# --- arguments ------------------------------------------------------------------------------------
expect_refused "tune seed -1" "--seed must be >= 0, got -1" tune cases/g1-paper.toml --seed -1
expect_refused "dataset seed -1" "--seed must be >= 0, got -1" dataset --plants 2 --seed -1 --out "$work/x.csv"
expect_refused "train epochs 0" "--epochs must be in [1, 1000000000], got 0" train --data "$work/ds.csv" --out "$work/m.json" --epochs 0
expect_refused "tune plant-timeout 0" "--plant-timeout must be > 0, got 0" tune cases/g1-paper.toml --plant-timeout 0
expect_refused "bench budget 1" "--budget must be in [2, 10000], got 1" bench tuning --budget 1
expect_refused "policy dead-zone -1" "--dead-zone must be >= 0, got -1" policy evaluate models/uslc-policy.json --data "$work/ds.csv" --dead-zone -1
expect_refused "policy dead-zone nan" "--dead-zone must be a finite number >= 0, got 'nan'" policy evaluate models/uslc-policy.json --data "$work/ds.csv" --dead-zone nan
expect_ok "policy dead-zone 0" policy evaluate models/uslc-policy.json --data "$work/ds.csv" --dead-zone 0
expect_refused "train unknown exclude-family" "--exclude-family: no row of family 'no-such'" train --data "$work/ds.csv" --out "$work/m.json" --exclude-family no-such
sed 's/kd = 1.0/kd = 0.0/' cases/g1-paper.toml > "$work/kd0.toml"
expect_refused "uslc kd = 0" "method uslc needs initial gains > 0" tune "$work/kd0.toml"
sed 's/kd = 1.0/kd = 0.0\nfixed = ["kd"]/' cases/g1-paper.toml | sed 's/^cycles = 100/cycles = 3/' > "$work/pi.toml"
expect_ended "uslc kd fixed at 0" tune "$work/pi.toml" --json --quiet
check "fixed kd stays 0" $py -c "import json; j=json.load(open('$work/ok.out')); assert j['best']['gains']['kd'] == 0, j['best']"

# Datasets: CRLF read, a duplicate column and a constant set refused.
"$uslc" dataset --plants 12 --seed 5 --rows-per-plant 4 --augment 0 --quiet --out "$work/big.csv" > /dev/null
sed 's/$/\r/' "$work/big.csv" > "$work/crlf.csv"
expect_ok "train CRLF dataset" train --data "$work/crlf.csv" --out "$work/crlf.json" --epochs 2 --hidden 4
expect_ok "train LF dataset" train --data "$work/big.csv" --out "$work/lf.json" --epochs 2 --hidden 4
check "CRLF and LF train the same model" cmp -s <($py -c "import json; j=json.load(open('$work/crlf.json')); print(json.dumps(j['weights'], sort_keys=True))") <($py -c "import json; j=json.load(open('$work/lf.json')); print(json.dumps(j['weights'], sort_keys=True))")
$py - "$work/big.csv" "$work/dup.csv" <<'PY'
import sys
lines = open(sys.argv[1]).read().splitlines()
header = lines[0].split(",")
lines[0] = ",".join(header + ["family"])
out = [lines[0]] + [l + ",x" for l in lines[1:]]
open(sys.argv[2], "w").write("\n".join(out) + "\n")
PY
expect_refused "train duplicate column" "names the column 'family' twice" train --data "$work/dup.csv" --out "$work/m.json"
$py - "$work/big.csv" "$work/const.csv" <<'PY'
import sys
lines = open(sys.argv[1]).read().splitlines()
open(sys.argv[2], "w").write("\n".join([lines[0]] + [lines[1]] * 30) + "\n")
PY
expect_refused "train constant dataset" "every row of x is the same" train --data "$work/const.csv" --out "$work/m.json"

# Long inputs are cut to 80 characters in messages.
long=$($py -c "print('x' * 5000)")
expect_refused "long method name" "--method: unknown method" tune cases/g1-paper.toml --method "$long"
check "long method name: cut" test "$(wc -c < "$work/err")" -lt 300
expect_refused "long pid" "is not a number" step --plant "1/(s+1)" --pid "1,$long,0"
check "long pid: cut" test "$(wc -c < "$work/err")" -lt 300

finish "hardening CLI"

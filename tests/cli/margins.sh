#!/usr/bin/env bash
# End-to-end test of uslc margins: gain and phase margins and their crossovers equal Octave
# control's margin() on delay-free loops (1e-6 relative), the stable flag, the text form, and
# the refusals. The delayed analytic loops are in tests/test_loop_margins.cpp.
uslc=$1
source "$(dirname "$0")/common.sh"

# plant | Kp,Ki,Kd,N | the same loop in Octave. Stable loops only: of an unstable one Octave writes a
# negative phase margin plus 360 and may pick another crossing.
loops=(
  "1/(s+1)^3|2,0,0,100|2/(s+1)^3"
  "1/(s*(s+1)*(0.2*s+1))|0.8,0.1,0.3,20|(0.8+0.1/s+0.3*20*s/(s+20))/(s*(s+1)*(0.2*s+1))"
  "4/(s^2+0.5*s+4)|0.1,0.4,0.01,50|(0.1+0.4/s+0.01*50*s/(s+50))*4/(s^2+0.5*s+4)"
  "(1-0.5*s)/(s+1)^2|0.6,0.5,0,100|(0.6+0.5/s)*(1-0.5*s)/(s+1)^2"
)
i=0
for loop in "${loops[@]}"; do
  IFS='|' read -r plant pid octave_loop <<< "$loop"
  "$uslc" margins --plant "$plant" --pid "$pid" --json > "$work/u$i.json"
  check "margins $plant exits 0" test $? -eq 0
  octave --no-gui --quiet --eval "pkg load control; s = tf('s'); [gm, pm, wpc, wgc] = margin($octave_loop); printf('%.17g %.17g %.17g %.17g\n', gm, pm, wpc, wgc);" \
    > "$work/o$i.txt" 2> /dev/null
  check "margins $plant equal Octave's" "$py" - "$work/u$i.json" "$work/o$i.txt" <<'PY'
import json, math, sys
u = json.load(open(sys.argv[1]))
gm, pm, wpc, wgc = (float(v) for v in open(sys.argv[2]).read().split())
def same(a, b):
    if b is None or math.isinf(b) or math.isnan(b):
        return a is None
    return a is not None and abs(a - b) <= 1e-6 * abs(b)
ok = (same(u["gain_margin"], gm) and same(u["phase_margin"], pm) and
      same(u["phase_crossover"], wpc) and same(u["gain_crossover"], wgc) and u["stable"])
if not ok:
    print("uslc", u, "octave", gm, pm, wpc, wgc)
sys.exit(0 if ok else 1)
PY
  i=$((i + 1))
done

"$uslc" margins --plant "1/(s+1)^3" --pid 10,0,0 > "$work/unstable.txt"
check "an unstable loop says so" grep -q "^closed loop    UNSTABLE" "$work/unstable.txt"
check "its gain margin is 0.8" grep -q "^gain margin    0.8 (-1.938 dB) at 1.732 rad/s" "$work/unstable.txt"

expect_refused() {  # name pattern args...
  local name=$1 pattern=$2
  shift 2
  "$uslc" margins "$@" > "$work/out" 2> "$work/err"
  check "$name: exit 2" test $? -eq 2
  check "$name: says why" grep -qF -- "$pattern" "$work/err"
  check "$name: prints nothing" test ! -s "$work/out"
}
expect_refused "biproper plant" "must be strictly proper" --plant "(s+2)/(s+1)" --pid 1,0,0
expect_refused "two gains" "--pid: expected KP,KI,KD[,N]" --plant "1/(s+1)" --pid 1,2
expect_refused "N = 0" "N" --plant "1/(s+1)" --pid 1,0,0,0
expect_refused "no pid" "--pid is required" --plant "1/(s+1)"
finish margins

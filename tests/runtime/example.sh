#!/usr/bin/env bash
# Runs examples/runtime_loop.cpp: it must exit 0 (learned, verified, committed) and print the
# done status and the committed gains (finite numbers).
set -u
exe="$1"
out="$("$exe")"
rc=$?
printf '%s\n' "$out"
if [ "$rc" -ne 0 ]; then echo "FAIL: exit status $rc"; exit 1; fi
num='-?[0-9]+(\.[0-9]+)?(e[-+]?[0-9]+)?'
grep -qE "status done" <<<"$out" || { echo "FAIL: no 'status done' line"; exit 1; }
grep -qE "^committed gains kp $num ki $num kd $num n $num$" <<<"$out" ||
  { echo "FAIL: no finite committed gains line"; exit 1; }
echo "OK"

# Sourced by the CLI test scripts: a scratch directory removed at exit, check NAME CMD... that
# records a failure instead of stopping, and finish WHAT that reports and sets the exit status.
set -uo pipefail
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
py=/usr/bin/python3
check() {
  local name=$1
  shift
  if "$@"; then echo "ok   $name"; else echo "FAIL $name"; failures=$((failures + 1)); fi
}
# ended RC: uslc tune ran to its end, whatever it achieved (0: accomplished, 3: ended without;
# 2 is an error).
ended() { test "$1" -eq 0 -o "$1" -eq 3; }
finish() {
  if [ "$failures" -ne 0 ]; then echo "$failures $1 checks failed"; exit 1; fi
  echo "all $1 checks passed"
}

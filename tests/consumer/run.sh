#!/usr/bin/env bash
# Installs the build into a temporary prefix and uses it from outside the repository: builds a
# consumer and examples/tune_plant.cpp with find_package(uslc CONFIG) against it and runs them,
# runs the installed CLI on an installed case, imports the installed Python package; each must
# find the installed policy (PREFIX/share/uslc), which the last step proves by breaking it.
set -euo pipefail
build_dir=$1
source_dir=$2
examples_dir=$3
python=${4:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix="$work/prefix"
policy="$prefix/share/uslc/models/uslc-policy.json"
cmake --install "$build_dir" --prefix "$prefix" >/dev/null
test -f "$policy" && test -f "$prefix/share/uslc/cases/g1-paper.toml" && test -f "$prefix/share/uslc/cases/ah/ah-lags-n2.toml"
cmake -S "$source_dir" -B "$work/build" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release \
  -DUSLC_EXAMPLES_DIR="$examples_dir" >/dev/null
cmake --build "$work/build" -j2 >/dev/null
"$work/build/consumer"
# Installed next to the CLI, the example finds the installed policy (../share/uslc).
mkdir -p "$work/elsewhere"
cp "$work/build/tune_plant" "$prefix/bin/"
out=$(cd "$work/elsewhere" && "$prefix/bin/tune_plant")
echo "$out"
grep -qx "policy $policy" <<<"$out" || { echo "tune_plant did not use the installed policy" >&2; exit 1; }
# The installed CLI, run outside the repository, on an installed case (by its path, and by the
# relative name the README uses: found in PREFIX/share/uslc).
# Exit 3: G1 ends without meeting its target (README); 2 would be an error.
rc=0; (cd "$work/elsewhere" && "$prefix/bin/uslc" tune "$prefix/share/uslc/cases/g1-paper.toml" --quiet) || rc=$?
[ "$rc" -eq 3 ] || { echo "tune g1-paper: exit $rc, expected 3" >&2; exit 1; }
rc=0; (cd "$work/elsewhere" && "$prefix/bin/uslc" tune cases/g1-10-1-1.toml --quiet --json >"$work/relative.json") || rc=$?
[ "$rc" -eq 3 ] || { echo "tune g1-10-1-1: exit $rc, expected 3" >&2; exit 1; }
if [ -n "$python" ] && [ -d "$prefix/lib/python3/dist-packages/uslc" ]; then
  (cd "$work/elsewhere" && PYTHONPATH="$prefix/lib/python3/dist-packages" "$python" -c "
import sys, uslc
assert uslc.__file__.startswith('$prefix/'), uslc.__file__
assert str(uslc.shipped_policy_path()) == '$policy', uslc.shipped_policy_path()
r = uslc.tune('exp(-2*s)/(10*s+1)', experiment={'duration': 40.0, 'sample_time': 0.02},
              controller={'kp': 1.0, 'ki': 0.1, 'kd': 0.5}, learning={'cycles': 5})
print('python: installed package, gains', tuple(r.gains))
")
fi
# Breaking the installed policy must break the CLI: the file it read is the installed one.
echo '{"broken": true}' >"$policy"
# Started through PATH (argv[0] is then "uslc"), it still finds its installation.
rc=0; (cd "$work/elsewhere" && PATH="$prefix/bin:$PATH" uslc tune cases/g1-paper.toml --quiet 2>"$work/err") || rc=$?
if [ "$rc" -ne 2 ]; then
  echo "the CLI did not read the installed policy" >&2
  exit 1
fi
grep -q "$policy" "$work/err" || { cat "$work/err" >&2; exit 1; }
echo "consumer: installed package, CLI, example and Python module use PREFIX/share/uslc"

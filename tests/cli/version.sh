#!/usr/bin/env bash
# uslc --version: one line "uslc <the project version of CMakeLists.txt>", then " (git <describe>)"
# when the build was configured in a git checkout; exit 0, nothing on stderr.
uslc=$1
src=$2
source "$(dirname "$0")/common.sh"

version=$(sed -n 's/^project(uslc VERSION \([0-9][0-9.]*\) .*/\1/p' "$src/CMakeLists.txt")
check "the project version is found" test -n "$version"
"$uslc" --version > "$work/out" 2> "$work/err"
check "--version exits 0" test $? -eq 0
check "--version prints one line" test "$(wc -l < "$work/out")" -eq 1
check "--version: uslc and the project version" \
  grep -Eq "^uslc ${version//./\\.}( \(git [A-Za-z0-9._+-]+\))?\$" "$work/out"
check "--version writes nothing on stderr" test ! -s "$work/err"
if git -C "$src" rev-parse --git-dir > /dev/null 2>&1; then
  check "--version names the commit" grep -q "(git " "$work/out"
fi
"$uslc" > /dev/null 2> "$work/err"
check "no subcommand still exits 2" test $? -eq 2

finish "version CLI"

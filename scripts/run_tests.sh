#!/usr/bin/env bash
# Run every test of the workspace with pytest (expects scripts/env.sh to be sourced).
# Without arguments: two pytest processes, everything but tests/lab, then tests/lab (the
# two-host tests need a process whose first DDS participant is theirs: tests/lab/conftest.py).
# With arguments: one pytest process with them.
# Exits non-zero on any failure, and also when no test was collected (pytest exit code 5).
set -uo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
run() {
  python -m pytest "$@"
  local rc=$?
  if [ "$rc" -eq 5 ]; then
    echo "run_tests: no tests were collected ($*)" >&2
  fi
  return "$rc"
}
if [ "$#" -gt 0 ]; then
  run "$@"
  exit $?
fi
run --ignore=tests/lab
rc_main=$?
run tests/lab
rc_lab=$?
[ "$rc_main" -eq 0 ] && [ "$rc_lab" -eq 0 ]

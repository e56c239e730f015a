#!/usr/bin/env bash
# Run every test of the workspace with pytest (expects scripts/env.sh to be sourced).
# Exits non-zero on any failure, and also when no test was collected (pytest exit code 5).
set -uo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
python -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "run_tests: no tests were collected" >&2
fi
exit "$rc"

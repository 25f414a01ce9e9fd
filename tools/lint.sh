#!/usr/bin/env bash
# Quality gates of the test command (configuration: pyproject.toml, one place):
# ruff, the ament linters that exist on PyPI (ament_flake8, ament_pep257; ament_copyright is not
# published there and is skipped), and mypy (strict on the maths modules).
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
bin=.venv/bin
fail=0
step() { printf 'lint: %-16s' "$1"; }
run() {  # name, command...
  local name=$1; shift
  step "$name"
  local out
  if out=$("$@" 2>&1); then echo "ok"; else echo "FAILED"; echo "$out" | tail -n 40; fail=1; fi
}
PY_DIRS=(src test bench tools conftest.py)
run ruff "$bin/ruff" check --quiet "${PY_DIRS[@]}"
run ament_flake8 "$bin/ament_flake8" --config tools/ament_flake8.ini src test bench
# ament convention, plus D213 ignored: armlab writes PEP 257's own multi-line form (summary on the
# first line, D212) like the Python standard library rather than ament's second-line form.
run ament_pep257 "$bin/ament_pep257" --add-ignore D213 D413 -- src
step ament_copyright; echo "skipped (not published on PyPI)"
# mypy: strict on the maths of arm_description, arm_fem_model and arm_dbm_model; checked (not
# strict) on the node shells and the other packages.
mapfile -t STRICT < <(.venv/bin/python tools/maths_modules.py --strict-files)
mapfile -t LOOSE < <(.venv/bin/python tools/maths_modules.py --loose-files)
# The two mypy runs side by side (one core each), each with its own cache.
strict_out=$(mktemp); loose_out=$(mktemp)
trap 'rm -f "$strict_out" "$loose_out"' EXIT
"$bin/mypy" --strict --cache-dir .mypy_cache/strict --no-error-summary "${STRICT[@]}" > "$strict_out" 2>&1 &
strict_pid=$!
"$bin/mypy" --cache-dir .mypy_cache/loose --no-error-summary --check-untyped-defs "${LOOSE[@]}" > "$loose_out" 2>&1 &
loose_pid=$!
report() {  # name, pid, output file
  step "$1"
  if wait "$2"; then echo "ok"; else echo "FAILED"; tail -n 40 "$3"; fail=1; fi
}
report mypy-strict "$strict_pid" "$strict_out"
report mypy "$loose_pid" "$loose_out"
exit $fail

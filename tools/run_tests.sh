#!/usr/bin/env bash
# The whole test suite (README: `make test`). make calls it inside tools/in_netns.sh with the ROS
# network settings and the built workspace sourced. Arguments go to pytest; with arguments the
# quality gates are skipped (handy for one package: `make test ARGS="src/arm_fem_model/test"`).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
# A domain of its own for this run (inside the private namespace nothing else can hear it).
export ROS_DOMAIN_ID=${ARMLAB_TEST_DOMAIN_ID:-$(( $$ % 100 + 1 ))}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
py=.venv/bin/python
if [ $# -gt 0 ]; then
  exec "$py" -m pytest "$@"
fi
status=0
tools/lint.sh || status=1
# Coverage of the maths/logic modules (tools/maths_modules.py), floor enforced below.
# Two phases. 1: every test but the real-time ones in ARMLAB_TEST_WORKERS pytest-xdist workers
# (default 2; each its own ROS domain, conftest.py; a test file per worker at a time). 2: the tests
# marked `quiet_machine` (a real-time bridge that must keep its 25 Hz deadlines: with another worker
# beside it, e.g. a whole graph run, its bridge e-stopped on "3 consecutive overruns" in 2 of 4 full
# runs, 2026-12-17) serially, with the machine to themselves. ARMLAB_TEST_WORKERS=1: all serial.
omit=$("$py" tools/maths_modules.py --coverage-omit)
rc=$(mktemp)
trap 'rm -f "$rc"' EXIT
printf '[run]\nbranch = True\nsource = src\nomit = */test/*,*/setup.py,%s\n' "$omit" > "$rc"
rm -f .coverage .coverage.*
workers=${ARMLAB_TEST_WORKERS:-2}
parallel=()
if [ "$workers" -gt 1 ]; then parallel=(-n "$workers" --dist loadfile); fi
# --durations: the slowest tests of each phase in the log (the suite's time budget is ~10 min).
"$py" -m pytest -m "not slow and not quiet_machine" "${parallel[@]}" --cov --cov-config="$rc" \
  --cov-report= --durations=20 || status=1
"$py" -m pytest -m "not slow and quiet_machine" --cov --cov-config="$rc" --cov-append --cov-report= \
  --durations=10 || status=1
floor=$(sed -n 's/^fail_under *= *//p' pyproject.toml | head -n 1)
echo "coverage of the maths modules (floor ${floor}%):"
"$py" -m coverage report --rcfile="$rc" --skip-covered --fail-under="$floor" | tail -n 25 || status=1
exit $status

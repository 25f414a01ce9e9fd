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
# ARMLAB_TEST_WORKERS=N (N > 1) runs the suite in N pytest-xdist workers (each its own ROS domain,
# conftest.py; a test file per worker at a time; real-time tests take the machine to themselves):
# 2 workers took ~10 min against ~15 serial here (2026-12-17), but in 2 of 4 such full runs a
# real-time fault test's bridge e-stopped on "3 consecutive overruns" (a module fixture of the other
# worker, e.g. a whole graph, is not covered by the lock). Serial, the default, has not shown it.
omit=$("$py" tools/maths_modules.py --coverage-omit)
rc=$(mktemp)
trap 'rm -f "$rc"' EXIT
printf '[run]\nbranch = True\nsource = src\nomit = */test/*,*/setup.py,%s\n' "$omit" > "$rc"
rm -f .coverage .coverage.*
workers=${ARMLAB_TEST_WORKERS:-1}
parallel=()
if [ "$workers" -gt 1 ]; then parallel=(-n "$workers" --dist loadfile); fi
"$py" -m pytest -m "not slow" "${parallel[@]}" --cov --cov-config="$rc" --cov-report= || status=1
floor=$(sed -n 's/^fail_under *= *//p' pyproject.toml | head -n 1)
echo "coverage of the maths modules (floor ${floor}%):"
"$py" -m coverage report --rcfile="$rc" --skip-covered --fail-under="$floor" | tail -n 25 || status=1
exit $status

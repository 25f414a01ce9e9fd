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
omit=$("$py" tools/maths_modules.py --coverage-omit)
rm -f .coverage
"$py" -m coverage run --branch --source=src --omit="*/test/*,*/setup.py,$omit" -m pytest -m "not slow" || status=1
floor=$(sed -n 's/^fail_under *= *//p' pyproject.toml | head -n 1)
echo "coverage of the maths modules (floor ${floor}%):"
"$py" -m coverage report --skip-covered --fail-under="$floor" | tail -n 25 || status=1
exit $status

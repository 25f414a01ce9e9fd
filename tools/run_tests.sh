#!/usr/bin/env bash
# The whole test suite (README: `make test`). Called by make inside tools/in_netns.sh with the
# ROS network settings and the built workspace sourced.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
# A domain of its own for this run (inside the private namespace nothing else can hear it).
export ROS_DOMAIN_ID=${ARMLAB_TEST_DOMAIN_ID:-$(( $$ % 100 + 1 ))}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
exec .venv/bin/python -m pytest "$@"

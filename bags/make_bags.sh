#!/usr/bin/env bash
# Regenerate the runs that ship in bags/ (from the repository root, after `make build`).
#
#   bags/make_bags.sh                   everything below
#   bags/make_bags.sh --identify-only   only the identification and the physics models file
#                                       (= `make models`; IDENTIFY_ARGS is passed to identify,
#                                       e.g. IDENTIFY_ARGS="--bridge-seed 3")
#   bags/make_bags.sh --moves-only      only the two moves
#
#   bags/identify_physics     identify on the physics sim (2000 samples, lockstep; fit from where every
#                             joint entered its band, input operating point u0 and the gravity term u_g(q)
#                             for shoulder, elbow, wrist: docs/DBM.md); its models file is copied to
#                             src/arm_supervisor/config/physics_models.yaml; the same on the nominal
#                             rig gives src/arm_supervisor/config/physics_models_nominal.yaml
#   bags/paper_move_physics   the paper's move through the whole graph on the physics sim + report
#   bags/paper_move_table2    the same on the table2 plant (Table 2's models as the arm) + report
#
# Every ROS process runs under the network rule, inside one private network namespace per run.
# Logs are not kept; graph.json (absolute paths of this machine) is reduced to its portable keys.
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/ros_env.sh          # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS_DOMAIN_ID of its own
set +u; source install/setup.bash; set -u
bin=install/arm_supervisor/lib/arm_supervisor

if [ "${1:-}" != "--moves-only" ]; then
  rm -rf bags/identify_physics
  # shellcheck disable=SC2086  # IDENTIFY_ARGS is a list of words
  tools/in_netns.sh "$bin/identify" --plant physics --out bags/identify_physics ${IDENTIFY_ARGS:-}
  cp bags/identify_physics/models.yaml src/arm_supervisor/config/physics_models.yaml
  # The nominal rig's models (graph --rig nominal uses them): the same experiment on the arm as drawn;
  # only its models file is kept.
  nominal=$(mktemp -d)
  # shellcheck disable=SC2086  # IDENTIFY_ARGS is a list of words
  tools/in_netns.sh "$bin/identify" --plant physics --rig nominal --out "$nominal/identify" ${IDENTIFY_ARGS:-}
  cp "$nominal/identify/models.yaml" src/arm_supervisor/config/physics_models_nominal.yaml
  rm -rf "$nominal"
  make build >/dev/null   # install the new physics_models.yaml where the graph looks for it
  for f in src/arm_supervisor/config/physics_models.yaml src/arm_supervisor/config/physics_models_nominal.yaml; do
    if grep -q "flags:" "$f"; then
      echo "make_bags: the identified models in $f carry sanity flags (see its identification report):" >&2
      grep -A3 "flags:" "$f" >&2
    fi
  done
fi
if [ "${1:-}" = "--identify-only" ]; then
  rm -rf bags/identify_physics/logs
  du -sh bags/identify_physics
  exit 0
fi

for plant in ${PLANTS:-physics table2}; do
  out=bags/paper_move_$plant
  rm -rf "$out"
  extra=""
  # MOVE_ARGS_<plant> is passed to move, e.g. MOVE_ARGS_table2=--from-current
  var="MOVE_ARGS_$plant"; extra="${!var:-}"
  tools/in_netns.sh "$bin/graph" --plant "$plant" --out "$out" ${extra:+-- $extra} \
    || echo "make_bags: graph exited $? for $plant (see $out/summary.json)"
  [ -f "$out/bag/metadata.yaml" ] || { echo "make_bags: no bag for $plant" >&2; exit 1; }
  # graph writes the report whenever the move was recorded; write it in any case.
  [ -f "$out/report/metrics.json" ] || "$bin/compare" "$out/bag" --out "$out/report"
  # graph.json holds absolute paths of this machine: keep only what `compare` reads back portably
  # (the DBM model kind the node inverted; the models file is then the plant's default).
  .venv/bin/python -c 'import json, sys; p = sys.argv[1]; g = json.load(open(p))
json.dump({k: g[k] for k in ("plant", "feedforward", "timing", "dbm_model") if k in g}, open(p, "w"), indent=2)' \
    "$out/graph.json"
done
rm -rf bags/*/logs bags/*/params  # params/ holds absolute paths of this machine (the graph wrote them)
du -sh bags/*/

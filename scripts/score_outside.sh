#!/usr/bin/env bash
# Score an outside planner through the ROS stack: start it in a private ROS domain, run
# `padai stack up --external-planner NAME` on padai eval's episodes, stop it.
# Usage: scripts/score_outside.sh SCRIPT NAME SCENARIO OUT.json [padai stack up options]
#   e.g. scripts/score_outside.sh examples/lane_follower.py lane_follower crossroad \
#          results/gate/crossroad-lane_follower-gated.json --episodes 100 --seed 1000 --gate
# The outside node's log goes next to OUT.json (OUT.json.log). Run it in the environment of
# scripts/env.sh.
set -euo pipefail
(($# >= 4)) || { echo 'usage: scripts/score_outside.sh SCRIPT NAME SCENARIO OUT.json [OPTION...]' >&2
                 exit 2; }
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONUNBUFFERED=1
exec "$(dirname "$0")/with_ros_domain.sh" bash -c '
  script=$1 name=$2 scenario=$3 out=$4; shift 4
  mkdir -p "$(dirname "$out")"
  python "$script" > "$out.log" 2>&1 &
  outside=$!
  trap "kill -TERM $outside 2>/dev/null; wait $outside 2>/dev/null || true" EXIT
  padai stack up --external-planner "$name" --scenario "$scenario" \
    --domain-id "$ROS_DOMAIN_ID" --json "$out" "$@"
' score_outside "$@"

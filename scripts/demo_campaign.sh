#!/usr/bin/env bash
# `make demo`, campaign stage (exec'd by scripts/demo.sh with scripts/env.sh sourced):
# bring up the simulated rig graph (sim_rig, kinematics_node, recorder, sequencer) on a private
# ROS domain, run the thesis campaign into bags/<timestamp>-thesis/ (bags/latest -> it), analyse
# it and print the results table. Logs: log/demo/<timestamp>/. Everything is stopped on exit.
#   DEMO_PLAN=demo  scripts/demo_campaign.sh     # the short plan instead of thesis
#   DEMO_AS_BUILT=nominal scripts/demo_campaign.sh  # the nominal plant instead of as_built thesis
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
if [ -z "${SUPERB_ROOT:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/env.sh
fi

PLAN=${DEMO_PLAN:-thesis}
STAMP=$(date +%Y%m%d-%H%M%S)
CAMPAIGN="$STAMP-$PLAN"
LOGDIR="$ROOT/log/demo/$STAMP"
BAGS="$ROOT/bags"
mkdir -p "$LOGDIR/ros" "$BAGS"
export ROS_DOMAIN_ID=${DEMO_DOMAIN_ID:-$((201 + $$ % 31))}   # private: 201..231
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="$LOGDIR/ros"
export PYTHONUNBUFFERED=1

# sim_rig relaxes drive_node's timeouts itself (relaxed_timeouts, docs/drives.md): the
# simulation shares one GIL between plant, drives and nodes on a 2-core machine.
declare -A PIDS=()
ORDER=()
start() {  # start NAME PKG EXE [ARGS...]: a background node, output in $LOGDIR/NAME.log
  local name=$1; shift
  ros2 run "$@" >"$LOGDIR/$name.log" 2>&1 &
  PIDS[$name]=$!
  ORDER+=("$name")
}
stop_one() {  # SIGINT, then SIGTERM, then SIGKILL (bounded waits), one process by its pid
  local pid=${PIDS[$1]:-}
  [ -n "$pid" ] || return 0
  if kill -0 "$pid" 2>/dev/null; then
    kill -INT "$pid" 2>/dev/null || true
    for sig in TERM KILL; do
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -0 "$pid" 2>/dev/null && kill -"$sig" "$pid" 2>/dev/null || true
    done
  fi
  wait "$pid" 2>/dev/null || true
  unset "PIDS[$1]"
}
cleanup() {
  local i
  for ((i=${#ORDER[@]}-1; i>=0; i--)); do stop_one "${ORDER[$i]}"; done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

alive() {
  local name
  for name in "$@"; do
    if ! kill -0 "${PIDS[$name]}" 2>/dev/null; then
      echo "demo: $name died; its log ($LOGDIR/$name.log):" >&2
      tail -n 40 "$LOGDIR/$name.log" >&2
      return 1
    fi
  done
}

echo "== simulated rig graph on ROS_DOMAIN_ID=$ROS_DOMAIN_ID (logs in $LOGDIR) =="
start kinematics superb_kinematics kinematics_node
start recorder superb_experiments recorder --ros-args -p bags_root:="$BAGS"
start sequencer superb_experiments sequencer --ros-args -p auto_confirm_locks:=true \
  -p drive_timeout:=1.5 -p loadcell_timeout:=1.5 -p motion_margin:=20.0

# The runs are grouped by build. sim_rig builds its plant at start-up, so each build gets a
# fresh sim_rig started with that build; the campaign (--sim) also sets and reads back the
# sim_rig 'build' parameter before the runs of a build.
T0=$(date +%s)
status=0
for build in balanced unbalanced; do
  if ! ros2 run superb_experiments campaign "$PLAN" --campaign "$CAMPAIGN" --builds "$build" \
      --list-only >/dev/null 2>&1; then
    continue  # no run of this build in the plan
  fi
  echo "== sim_rig (build $build) =="
  start "sim_rig_$build" superb_drivers sim_rig --ros-args -p build:="$build" \
    -p as_built:="${DEMO_AS_BUILT:-thesis}"
  alive kinematics recorder sequencer "sim_rig_$build"
  if ! ros2 run superb_experiments campaign "$PLAN" --campaign "$CAMPAIGN" --builds "$build" \
      --sim --yes --keep-going --retries 2; then
    status=1
  fi
  stop_one "sim_rig_$build"
done
ln -sfn "$CAMPAIGN" "$BAGS/latest"
echo "== campaign $CAMPAIGN in $(( $(date +%s) - T0 )) s; bags/latest -> $CAMPAIGN =="

cleanup
trap - EXIT
echo "== analysis: analyze bags/latest =="
ros2 run superb_experiments analyze "$BAGS/latest" || status=1
exit $status

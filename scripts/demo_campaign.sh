#!/usr/bin/env bash
# `make demo`, campaign stage (exec'd by scripts/demo.sh with scripts/env.sh sourced):
# the sim bring-up (`bringup sim`: sim_rig, kinematics_node, recorder, sequencer, each with the
# rig's file; drive_node and loadcell_node configured and activated over their lifecycle
# services; DEMO_LAYOUT=processes: the rig's layout at 1 kHz instead) on a private ROS domain,
# once per build, runs the thesis campaign into bags/<timestamp>-thesis/ (bags/latest -> it);
# then the analysis prints the results table and `report` writes the campaign report
# bags/<campaign>/report.html (docs/report.md). Logs: log/demo/<timestamp>/. The bring-up stops
# its graph after each build (and on Ctrl-C).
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
export ROS_DOMAIN_ID=${DEMO_DOMAIN_ID:-$((1 + $$ % 101))}   # private: 1..101 (Linux ports)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="$LOGDIR/ros"
export PYTHONUNBUFFERED=1

# The simulated graph differs from the rig's files only by superb_drivers/sim/overrides.py
# (docs/testing.md). Nothing confirms a lock on its own: the campaign prompts for each, and a
# scripted operator answers on its standard input (the same prompt path a person uses; only a
# simulated drive bus accepts answers that do not come from a terminal).
trap 'exit 130' INT TERM  # (after the bring-up in the foreground has stopped its graph)
echo "== simulated rig graph on ROS_DOMAIN_ID=$ROS_DOMAIN_ID (logs in $LOGDIR) =="

# The runs are grouped by build. sim_rig builds its plant at start-up, so each build gets a
# fresh bring-up (the whole graph) started with that build; the campaign (--sim) also sets and
# reads back the sim_rig 'build' parameter before the runs of a build.
scripted_operator() {  # one answer per lock prompt: its name, recorded as who confirmed
  local n
  for ((n = 0; n < 1000; n++)); do echo "scripted-operator"; done
}
T0=$(date +%s)
status=0
for build in balanced unbalanced; do
  if ! ros2 run superb_experiments campaign "$PLAN" --campaign "$CAMPAIGN" --builds "$build" \
      --list-only >/dev/null 2>&1; then
    continue  # no run of this build in the plan
  fi
  echo "== bringup sim (build $build) =="
  if ! ros2 run superb_experiments bringup sim --build "$build" \
      --as-built "${DEMO_AS_BUILT:-thesis}" --layout "${DEMO_LAYOUT:-composed}" \
      --bags "$BAGS" --log-dir "$LOGDIR/$build" -- \
      ros2 run superb_experiments campaign "$PLAN" --campaign "$CAMPAIGN" --builds "$build" \
      --sim --yes --keep-going --retries 2 < <(scripted_operator); then
    status=1
  fi
done
ln -sfn "$CAMPAIGN" "$BAGS/latest"
echo "== campaign $CAMPAIGN in $(( $(date +%s) - T0 )) s; bags/latest -> $CAMPAIGN =="

echo "== analysis: analyze bags/latest =="
ros2 run superb_experiments analyze "$BAGS/latest" || status=1

# the report with the rigid-body band's low-pass (the raw maxima of a balanced run are the
# vibration and noise floor; docs/identification.md, "Measured on the whole thesis campaign")
echo "== report: report bags/latest --lowpass-hz 20 =="
REPORT="$BAGS/$CAMPAIGN/report.html"
if ros2 run superb_experiments report "$BAGS/latest" --lowpass-hz 20 --out "$REPORT"; then
  echo "campaign report: $REPORT"
else
  status=1
  [ -f "$REPORT" ] && echo "campaign report (with the problems it names): $REPORT"
fi
exit $status

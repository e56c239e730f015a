#!/usr/bin/env bash
# `make demo`: the simulated thesis campaign, end to end (expects scripts/env.sh to be sourced).
# Runs each stage whose executable exists and says plainly which stages are not built yet.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"

has() { ros2 pkg executables "$1" 2>/dev/null | grep -qx "$1 $2"; }

if has superb_experiments campaign; then
  exec bash scripts/demo_campaign.sh
fi

echo "demo: the campaign executable is not built yet; running the parts of the pipeline that exist."
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42}
echo "== interface round trip over DDS (superb_experiments interface_probe) =="
ros2 run superb_experiments interface_probe serve & server=$!
trap 'kill -INT $server 2>/dev/null || true; wait $server 2>/dev/null || true' EXIT
ros2 run superb_experiments interface_probe check --timeout 20
if has superb_kinematics model_report; then
  echo "== model figures (superb_kinematics model_report) =="
  ros2 run superb_kinematics model_report
fi

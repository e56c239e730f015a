# Source this file (bash) to get the Super-B runtime environment:
#   source scripts/env.sh
# - activates .venv (ROS 2 Jazzy wheels, tools) and sources install/setup.bash (our packages);
# - AMENT_PREFIX_PATH includes the venv, so the ament index finds rclpy and the std interfaces;
# - ROS_LOG_DIR inside the checkout (log/ros), localhost-only discovery unless already set;
# - when no ROS 2 command line is installed, puts scripts/ros2-shim on PATH: a small `ros2` that
#   supports `ros2 run PKG EXE [args]` and `ros2 pkg executables [PKG]`. A real ros2 is never shadowed.
# Run `make setup` first.

SUPERB_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SUPERB_ROOT

if [ ! -x "$SUPERB_ROOT/.venv/bin/python" ] || [ ! -f "$SUPERB_ROOT/install/setup.bash" ]; then
  echo "env.sh: the workspace is not set up; run 'make setup' in $SUPERB_ROOT first" >&2
  return 1 2>/dev/null || exit 1
fi

# Is a real ros2 there before we touch PATH? (remember across re-sourcing: the shim is not real)
if [ -z "${SUPERB_REAL_ROS2+x}" ]; then
  _superb_ros2="$(command -v ros2 2>/dev/null || true)"
  case "$_superb_ros2" in
    "$SUPERB_ROOT"/scripts/ros2-shim/*) _superb_ros2="" ;;
  esac
  export SUPERB_REAL_ROS2="$_superb_ros2"
  unset _superb_ros2
fi

# shellcheck disable=SC1091
VIRTUAL_ENV_DISABLE_PROMPT=${VIRTUAL_ENV_DISABLE_PROMPT:-1} source "$SUPERB_ROOT/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$SUPERB_ROOT/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$SUPERB_ROOT/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# shellcheck disable=SC1091
source "$SUPERB_ROOT/install/setup.bash"

export ROS_LOG_DIR="${ROS_LOG_DIR:-$SUPERB_ROOT/log/ros}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# service responses wait up to 2 s for the client to be discovered (config/fastdds_profiles.xml)
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$SUPERB_ROOT/config/fastdds_profiles.xml}"
export PYTHONDONTWRITEBYTECODE=1
export MPLCONFIGDIR="${MPLCONFIGDIR:-$SUPERB_ROOT/log/matplotlib}"
mkdir -p "$ROS_LOG_DIR"

if [ -z "$SUPERB_REAL_ROS2" ]; then
  case ":$PATH:" in
    *":$SUPERB_ROOT/scripts/ros2-shim:"*) ;;
    *) export PATH="$SUPERB_ROOT/scripts/ros2-shim:$PATH" ;;
  esac
fi

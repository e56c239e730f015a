#!/usr/bin/env bash
# One-command set-up of the Super-B workspace: venv with pinned ROS 2 Jazzy wheels and tools,
# the fix for the wheels' build-host paths, and a colcon build into install/.
# Idempotent: each step is skipped when its inputs did not change (stamps in .venv/ and build/).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
VENV="$ROOT/.venv"
PYTHON=${PYTHON:-python3.11}
mkdir -p log   # pip and colcon logs; also after `make clean`, which keeps .venv

die() { echo "setup: error: $*" >&2; exit 1; }
say() { echo "setup: $*"; }

# --- prerequisites -------------------------------------------------------------------------------
command -v "$PYTHON" >/dev/null 2>&1 || die "no '$PYTHON' found. The ROS 2 Jazzy wheels are built for CPython 3.11: install Python 3.11 (with venv and headers) or set PYTHON=/path/to/python3.11."
pyver=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) || die "'$PYTHON' does not run."
[ "$pyver" = "3.11" ] || die "'$PYTHON' is Python $pyver; the ROS 2 Jazzy wheels need CPython 3.11 (set PYTHON=...)."
"$PYTHON" -c 'import venv, ensurepip' 2>/dev/null || die "'$PYTHON' lacks the venv/ensurepip modules (Debian: apt-get install python3.11-venv)."
command -v cmake >/dev/null 2>&1 || die "no 'cmake' found (needed to build superb_msgs; Debian: apt-get install cmake)."
{ command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1; } || die "no C compiler found (cc/gcc; Debian: apt-get install build-essential)."
{ command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1; } || die "no C++ compiler found (c++/g++; Debian: apt-get install g++)."

hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }

# --- venv and pinned packages --------------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c 'import sys' 2>/dev/null; then
  say "creating $VENV with $PYTHON"
  rm -rf "$VENV"
  "$PYTHON" -m venv "$VENV"
fi
req_stamp=$(hash_of requirements/requirements.txt requirements/constraints.txt scripts/fix_ros_wheel_paths.py)
if [ "$(cat "$VENV/.superb-requirements" 2>/dev/null)" != "$req_stamp" ]; then
  say "installing pinned packages (requirements/requirements.txt, requirements/constraints.txt)"
  "$VENV/bin/python" -m pip install --disable-pip-version-check \
    -r requirements/requirements.txt -c requirements/constraints.txt > log/pip-install.log 2>&1 \
    || { grep -v 'is ignored: it is neither' log/pip-install.log | tail -40 >&2; die "pip install failed (full log: log/pip-install.log)"; }
  "$VENV/bin/python" scripts/fix_ros_wheel_paths.py --prefix "$VENV"
  echo "$req_stamp" > "$VENV/.superb-requirements"
else
  say "venv up to date"
fi

# --- chromium for the report's browser test (optional) -------------------------------------------
# Debian's chromium, driven by the pinned playwright package (docs/report.md). Installed where
# the machine allows (root and apt-get); otherwise the browser test skips and says why.
if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
  :
elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && [ -z "${SUPERB_NO_CHROMIUM:-}" ]; then
  say "installing chromium (Debian package, for the report's browser test; log/apt-chromium.log)"
  if timeout 600 env DEBIAN_FRONTEND=noninteractive bash -c \
      'apt-get -o DPkg::Lock::Timeout=120 update -qq && apt-get -o DPkg::Lock::Timeout=120 install -y -qq --no-install-recommends chromium' \
      > log/apt-chromium.log 2>&1; then
    say "chromium installed"
  else
    say "chromium not installed (see log/apt-chromium.log): the report's browser test will skip"
  fi
else
  say "no chromium and no root apt-get to install it: the report's browser test will skip"
fi

# --- colcon build --------------------------------------------------------------------------------
src_stamp=$( { echo "$req_stamp"; find src -type f -not -name '*.pyc' -not -path '*/__pycache__/*' \
  -not -path '*/.pytest_cache/*' | LC_ALL=C sort | xargs sha256sum; } | sha256sum | cut -d' ' -f1)
if [ -f install/setup.bash ] && [ "$(cat build/.superb-src 2>/dev/null)" = "$src_stamp" ]; then
  say "workspace build up to date"
  exit 0
fi
say "building the workspace with colcon (install/)"
# shellcheck disable=SC1091
source "$VENV/bin/activate"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export COLCON_LOG_PATH="$ROOT/log/colcon"
export PYTHONDONTWRITEBYTECODE=1
colcon build --base-paths src --build-base build --install-base install --symlink-install \
  --event-handlers console_cohesion- summary+ status- \
  --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
  > log/colcon-build.log 2>&1 || { tail -60 log/colcon-build.log >&2; die "colcon build failed (full log: log/colcon-build.log)"; }
tail -3 log/colcon-build.log
mkdir -p build && echo "$src_stamp" > build/.superb-src

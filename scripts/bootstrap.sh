#!/usr/bin/env bash
# Bring a fresh clone to a working stack: .venv with the pinned wheels, the wheel workarounds,
# and the colcon workspace. Each step is skipped when its stamp is newer than its inputs, so a
# second run takes seconds. A failing step stops with its name.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
STAMPS="$VENV/.stamps"

DID=0
step() { DID=1; echo "[bootstrap] $*" >&2; }
fail() { echo "[bootstrap] FAILED at step: $1" >&2; exit 1; }
newer() { # newer STAMP INPUT...: true when STAMP is missing or older than any input
  local stamp=$1; shift
  [ -f "$stamp" ] || return 0
  local f
  for f in "$@"; do
    if [ -d "$f" ]; then
      [ -n "$(find "$f" -newer "$stamp" -not -path '*/__pycache__*' -print -quit)" ] && return 0
    elif [ "$f" -nt "$stamp" ]; then
      return 0
    fi
  done
  return 1
}

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' \
    || fail "python ($PY is not CPython 3.11, which the ros-jazzy wheels need; set PYTHON=python3.11)"
  step "venv: creating $VENV"
  "$PY" -m venv "$VENV" || fail "venv"
fi
mkdir -p "$STAMPS"
# One bootstrap at a time: parallel test runs must not build the workspace twice at once.
exec 9>"$VENV/.bootstrap.lock"
flock 9

if newer "$STAMPS/requirements" requirements.lock; then
  step "requirements: installing pinned wheels from requirements.lock"
  "$VENV/bin/python" -m pip install --disable-pip-version-check -q -r requirements.lock \
    || fail "requirements (pip install -r requirements.lock)"
  touch "$STAMPS/requirements"
  rm -f "$STAMPS/workarounds"
fi

if newer "$STAMPS/workarounds" scripts/fix_ros_wheels.py; then
  step "workarounds: rewriting the wheels' CMake include paths"
  "$VENV/bin/python" scripts/fix_ros_wheels.py || fail "workarounds (scripts/fix_ros_wheels.py)"
  touch "$STAMPS/workarounds"
  rm -f "$STAMPS/colcon"
fi

# With --symlink-install, edits to Python modules need no rebuild; only what colcon installs does.
mapfile -t BUILD_INPUTS < <(find ros2_ws/src ros2_ws/compat \( -name package.xml -o -name setup.py -o -path "*/native/*.c" \
  -o -name setup.cfg -o -name CMakeLists.txt -o -name '*.msg' -o -name '*.srv' -o -path '*/config/*' \
  -o -path '*/launch/*' -o -path '*/terrains/*' -o -path '*/resource/*' \) -type f)
if newer "$STAMPS/colcon" "${BUILD_INPUTS[@]}" scripts/bootstrap.sh; then
  step "colcon: building ros2_ws"
  (
    # shellcheck disable=SC1091
    . "$VENV/bin/activate"
    export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
    cd ros2_ws
    BASES=(src)
    # tf2_msgs is not on PyPI: build the wire-compatible copy only where the system has none.
    if [ ! -e "$VENV/share/ament_index/resource_index/packages/tf2_msgs" ]; then
      BASES+=(compat)
    fi
    colcon --log-base log build --symlink-install --base-paths "${BASES[@]}" \
      --event-handlers console_cohesion- summary+ \
      --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF >build.log 2>&1 \
      || { tail -40 build.log >&2; exit 1; }
  ) || fail "colcon build (see ros2_ws/build.log)"
  touch "$STAMPS/colcon"
fi
[ "$DID" = 0 ] || echo "[bootstrap] ready" >&2

# Source this to get the stack's environment: the venv, the built workspace, and the ament
# index look-ups that rclpy does not set up by itself for PyPI wheels.
_ARCHIMEDE_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "$_ARCHIMEDE_ROOT/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# shellcheck disable=SC1091
. "$_ARCHIMEDE_ROOT/ros2_ws/install/setup.bash"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export ARCHIMEDE_ROOT="$_ARCHIMEDE_ROOT"
unset _ARCHIMEDE_ROOT

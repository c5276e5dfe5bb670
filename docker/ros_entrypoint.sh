#!/bin/bash
# The stack's environment in the container; `teleop`, `drive`, `view` ... as first argument run
# the stack's command line (archimede <command>), anything else runs as given.
set -e
source /opt/ros/jazzy/setup.bash
source /opt/archimede/ros2_ws/install/setup.bash
case "$1" in
  teleop|drive|view|record|replay|bag|describe|kinematics|driver)
    exec ros2 run archimede_bringup archimede "$@" ;;
esac
exec "$@"

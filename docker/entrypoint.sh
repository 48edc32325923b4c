#!/bin/bash
# Source ROS and the workspace, then run the command (default: the simulated graph).
set -e
source /opt/ros/jazzy/setup.bash
source /voa/ros2_ws/install/setup.bash
# The venv of the pip-only packages (its python runs the installed executables anyway).
export PATH=/opt/voa-venv/bin:$PATH
exec "$@"

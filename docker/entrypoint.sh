#!/bin/bash
# Source ROS 2 and the workspace install, then run the command (default: an interactive shell).
# Nothing is printed to stdout, so `docker compose run -T ... tar -c` output stays clean.
# No `set -e`: a setup script's harmless non-zero last status must not stop the container.
# shellcheck disable=SC1090,SC1091
source "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"
# shellcheck disable=SC1091
source /ws/install/setup.bash
exec "$@"

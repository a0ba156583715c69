#!/usr/bin/env bash
# Train the agent through the ROS graph: sim_node + agent_node as two processes.
#   launch_scripts/train.sh runs/paper -p preset:=paper [-p episodes:=400 ...] [-s num_obstacles:=20 ...]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
out="${1:?usage: train.sh OUTPUT_DIR [-p name:=value ...]}"; shift
exec "$here/../.venv/bin/python" "$here/sar_launch.py" train --output-dir "$out" "$@"

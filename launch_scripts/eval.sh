#!/usr/bin/env bash
# Evaluate a run's checkpoint greedily on held-out arenas (400-step limit).
#   launch_scripts/eval.sh runs/paper [-p eval_episodes:=40] [-p checkpoint:=path/to/checkpoint.pt]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
out="${1:?usage: eval.sh OUTPUT_DIR [-p name:=value ...]}"; shift
exec "$here/../.venv/bin/python" "$here/sar_launch.py" eval --output-dir "$out" "$@"

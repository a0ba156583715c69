#!/usr/bin/env bash
# The paper's full protocol for one preset: train 400 episodes (8 parts of 50), then evaluate
# 40 and 100 held-out arenas (the last weights, and best.pt when the preset validates), plus the
# random agent; every step through the ROS graph.
#   launch_scripts/paper_protocol.sh paper runs/paper      # or: strong runs/strong
#   launch_scripts/paper_protocol.sh strong runs/strong_seed1 -p seed:=1   # extra -p: training only
# Evaluation always uses the default held-out arenas (eval_seed 1000000), whatever the training seed.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
usage="usage: paper_protocol.sh PRESET OUTPUT_DIR [-p NAME:=VALUE ...]"
preset="${1:?$usage}"; out="${2:?$usage}"; shift 2
py="$here/../.venv/bin/python"
start=$(date +%s)
"$py" "$here/sar_launch.py" train --output-dir "$out" -p preset:="$preset" -p episodes:=400 "$@"
echo "training wall time: $(( $(date +%s) - start )) s" | tee "$out/train_wall_time.txt"
"$py" "$here/sar_launch.py" eval --output-dir "$out" -p preset:="$preset" -p eval_episodes:=40
"$py" "$here/sar_launch.py" eval --output-dir "$out" -p preset:="$preset" -p eval_episodes:=100
if [ -f "$out/best.pt" ]; then  # the run validated (e.g. preset strong_validated): its best weights too
  for episodes in 40 100; do
    "$py" "$here/sar_launch.py" eval --output-dir "$out" -p preset:="$preset" -p eval_episodes:="$episodes" \
      -p checkpoint:="$out/best.pt"
  done
fi
"$py" "$here/sar_launch.py" random --output-dir "$out" -p eval_episodes:=40

#!/usr/bin/env bash
# The main job, short: train a few episodes through the ROS graph, evaluate greedily on held-out
# arenas, run the random agent, and turn the recorded bags into the paper's tables and figures.
# Everything lands in runs/demo/ and bags/demo/. About 2-4 minutes on 2 cores.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/.."
cd "$root"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
py=.venv/bin/python
out=runs/demo
rm -rf "$out" bags/demo
"$py" launch_scripts/sar_launch.py train --output-dir "$out" \
    -p episodes:=10 -p episodes_per_part:=5 -p max_steps:=300 -p frames_every:=5
"$py" launch_scripts/sar_launch.py eval --output-dir "$out" -p eval_episodes:=5
"$py" launch_scripts/sar_launch.py random --output-dir "$out" -p eval_episodes:=5
for bag in bags/demo/train bags/demo/eval_5 bags/demo/random_5; do
    .venv/bin/bag_report "$bag" --episodes-per-part 5
done
echo
echo "demo done: logs and checkpoint in $out/, bags and reports in bags/demo/*/report/report.md"

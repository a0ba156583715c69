#!/usr/bin/env bash
# The paper's full protocol for one preset (or registered experiment): train 400 episodes (8 parts
# of 50), then evaluate 40 and 100 held-out arenas (the last weights, and best.pt when the
# configuration validates), plus the random agent on 40; every step through the ROS graph.
#   launch_scripts/paper_protocol.sh paper runs/paper      # or: strong, strong_nature, strong_dr, deploy runs/<preset>
#   launch_scripts/paper_protocol.sh strong runs/strong_seed1 -p seed:=1   # extra -p: training only
#   launch_scripts/paper_protocol.sh strong_nostall runs/strong_nostall    # sar_agent/sar_agent/experiments/*.yaml
# Evaluation always uses the default held-out arenas (eval_seed 1000000), whatever the training seed.
# Environment, for seed sweeps and tests (defaults = the protocol):
#   SAR_EVAL_SIZES="40 100"   the evaluations, in episodes each
#   SAR_RANDOM_EPISODES=40    the random agent's episodes; 0 skips it (its 0 % does not depend on the seed)
#   SAR_EVAL_MAX_STEPS=400    the step limit of evaluation and random episodes
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
usage="usage: paper_protocol.sh PRESET|EXPERIMENT OUTPUT_DIR [-p NAME:=VALUE ...]"
preset="${1:?$usage}"; out="${2:?$usage}"; shift 2
experiment="$(cd "$here/../sar_agent/sar_agent/experiments" && pwd)/$preset.yaml"  # the registry of this checkout
if [ -f "$experiment" ]; then
  learner="experiment:=$experiment"
else
  learner="preset:=$preset"
fi
eval_sizes="${SAR_EVAL_SIZES:-40 100}"
random_episodes="${SAR_RANDOM_EPISODES:-40}"
eval_limit="max_steps:=${SAR_EVAL_MAX_STEPS:-400}"
py="$here/../.venv/bin/python"
start=$(date +%s)
"$py" "$here/sar_launch.py" train --output-dir "$out" -p "$learner" -p episodes:=400 "$@"
echo "training wall time: $(( $(date +%s) - start )) s" | tee "$out/train_wall_time.txt"
for episodes in $eval_sizes; do
  "$py" "$here/sar_launch.py" eval --output-dir "$out" -p "$learner" -p eval_episodes:="$episodes" -p "$eval_limit"
done
if [ -f "$out/best.pt" ]; then  # the run validated (e.g. preset strong_validated): its best weights too
  for episodes in $eval_sizes; do
    "$py" "$here/sar_launch.py" eval --output-dir "$out" -p "$learner" -p eval_episodes:="$episodes" \
      -p checkpoint:="$out/best.pt" -p "$eval_limit"
  done
fi
if [ "$random_episodes" -gt 0 ]; then
  "$py" "$here/sar_launch.py" random --output-dir "$out" -p eval_episodes:="$random_episodes" -p "$eval_limit"
fi

"""In-process measurements behind docs/results.md (no ROS): greedy replays of a run's checkpoint,
its failure modes, the evaluation's noise, the auxiliary head, the baseline per condition.

Run from the repository root as modules, e.g. ``.venv/bin/python -m launch_scripts.experiments.eval_noise
runs/paper``. The experiment configurations themselves ship with sar_agent (``sar_agent/experiments/``).
"""

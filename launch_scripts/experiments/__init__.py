"""In-process measurements behind docs/results.md (no ROS): greedy replays of a run's checkpoint,
its failure modes and whether it had the victim in sight, the evaluation's noise, the auxiliary head,
the baseline and the privileged teachers per condition.

Run from the repository root as modules, e.g. ``.venv/bin/python -m launch_scripts.experiments.eval_noise
runs/paper``. The experiment configurations themselves ship with sar_agent (``sar_agent/experiments/``).
"""

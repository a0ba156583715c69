"""What a run's auxiliary head (aux_weight > 0) reads from the image: greedy in-process episodes
(DirectEnv, no ROS) on held-out arenas, and at every step the head's prediction of where the victim
is against the ground truth (sar_agent.task.victim_targets), beside what knowing nothing gives
(always the mean target, always the majority in-view answer).

    .venv/bin/python -m launch_scripts.experiments.aux_probe runs/strong_aux               # 10 arenas
    .venv/bin/python -m launch_scripts.experiments.aux_probe runs/strong_aux --episodes 40

Prints the mean bearing error (deg), the mean distance error (m) and the in-view accuracy over all
steps, each with its know-nothing baseline.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import torch

from launch_scripts.experiments.replays import checkpoint_parser
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.task import AUX_DISTANCE_SCALE, TaskConfig, victim_targets
from sar_agent.trainer import CHECKPOINT_NAME, EVAL_STEP_LIMIT, FrameStack, learner_from_checkpoint


def probe(run: Path, episodes: int, eval_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per step of greedy episodes: the head's raw outputs and the ground truth (both N x 4)."""
    learner = learner_from_checkpoint(run / CHECKPOINT_NAME, make_config("paper"))
    if not learner.aux_size:
        raise SystemExit(f"{run}: its learner has no auxiliary head (aux_weight 0)")
    env = DirectEnv(task_config=TaskConfig(max_steps=EVAL_STEP_LIMIT))
    predictions, truths = [], []
    try:
        for index in range(episodes):
            obs, info = env.reset(options={"arena_seed": eval_seed, "arena_index": index})
            frames = FrameStack(learner.cfg.frame_stack)
            observation, done = frames.reset(obs), False
            while not done:
                with torch.no_grad():
                    predicted = learner.online.forward_with_aux(torch.from_numpy(observation)[None])[1][0]
                predictions.append(predicted.numpy())
                truths.append(victim_targets(info["pose"], info["victim"]))
                action, _ = learner.act(observation, 0.0)
                obs, _, terminated, truncated, info = env.step(action)
                observation, done = frames.push(obs), terminated or truncated
    finally:
        env.close()
    return np.array(predictions, dtype=np.float64), np.array(truths, dtype=np.float64)


def bearing_error_deg(cos_sin: np.ndarray, truth: np.ndarray) -> float:
    error = np.arctan2(cos_sin[:, 1], cos_sin[:, 0]) - np.arctan2(truth[:, 1], truth[:, 0])
    return float(np.degrees(np.abs(np.remainder(error + math.pi, math.tau) - math.pi)).mean())


def main(argv: list[str]) -> int:
    args = checkpoint_parser(__doc__, episodes=10,
                             run_help="run folder with checkpoint.pt (trained with aux_weight > 0)").parse_args(argv)
    predicted, truth = probe(args.run, args.episodes, args.eval_seed)
    mean = np.broadcast_to(truth.mean(axis=0), truth.shape)
    in_view = truth[:, 3] > 0.5
    majority = in_view.mean() >= 0.5
    print(f"{args.run}: {len(truth)} greedy steps in {args.episodes} held-out arenas of seed {args.eval_seed}")
    print(f"bearing error {bearing_error_deg(predicted, truth):.1f} deg (the mean bearing always: "
          f"{bearing_error_deg(mean, truth):.1f} deg)")
    print(f"distance error {AUX_DISTANCE_SCALE * np.abs(predicted[:, 2] - truth[:, 2]).mean():.3f} m (the mean "
          f"distance always: {AUX_DISTANCE_SCALE * np.abs(mean[:, 2] - truth[:, 2]).mean():.3f} m)")
    print(f"in the view cone: {np.mean((predicted[:, 3] > 0) == in_view):.1%} right (always "
          f"{'yes' if majority else 'no'}: {np.mean(in_view == majority):.1%}); victim in the cone at "
          f"{in_view.mean():.1%} of the steps")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

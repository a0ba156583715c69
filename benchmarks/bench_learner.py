"""What one gradient step and one action cost, per learner configuration, on this CPU (no env, no ROS).

Each configuration's learner is filled with random camera-sized episodes, then times ``train_step`` on
freshly sampled batches (a sequence batch for a recurrent learner), ``act`` on one observation and
``act_batch`` for two robots at once (what a tick of two robots costs the agent), on one torch thread
as in training. Prints milliseconds and the ratio to the first configuration,
interleaving the configurations in rounds so that a slow patch of a shared machine hits them all
(the figures are medians over rounds).

    .venv/bin/python benchmarks/bench_learner.py                     # strong, strong_nature, strong_recurrent
    .venv/bin/python benchmarks/bench_learner.py strong paper --rounds 5
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

import numpy as np
import torch

from sar_agent.dqn import DQNLearner
from sar_agent.presets import config_named

EPISODE_STEPS, EPISODES = 100, 10


def filled_learner(name: str) -> DQNLearner:
    # Synchronous updates: the timing is the update's own, not the overlap's.
    learner = DQNLearner(replace(config_named(name), async_update=False))
    rng = np.random.default_rng(0)
    shape = learner.cfg.observation_shape
    for _ in range(EPISODES):
        obs = rng.integers(0, 256, shape, dtype=np.uint8)
        for step in range(EPISODE_STEPS):
            action, _ = learner.act(obs, 1.0, first=step == 0)
            next_obs = rng.integers(0, 256, shape, dtype=np.uint8)
            learner.observe(obs, action, 1.0, next_obs, False, step == EPISODE_STEPS - 1)
            obs = next_obs
    return learner


def time_round(learner: DQNLearner, updates: int, actions: int) -> tuple[float, float, float]:
    """(ms per gradient step, ms per action, ms per two robots' actions in one pass)."""
    batches = [learner.sample_batch() for _ in range(updates)]
    start = time.perf_counter()
    for batch in batches:
        learner.train_step(batch)
    update_ms = (time.perf_counter() - start) / updates * 1000
    obs = learner.replay.observations[0]
    start = time.perf_counter()
    for step in range(actions):
        learner.act(obs, 0.0, first=step == 0)
    act_ms = (time.perf_counter() - start) / actions * 1000
    pair = [obs, learner.replay.observations[1]]
    start = time.perf_counter()
    for step in range(actions):
        learner.act_batch(pair, [0.0, 0.0], [0, 1], [step == 0] * 2)
    return update_ms, act_ms, (time.perf_counter() - start) / actions * 1000


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("configs", nargs="*", default=["strong", "strong_nature", "strong_recurrent"],
                        help="presets or experiments; the first is the reference of the ratios")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--updates", type=int, default=30, help="gradient steps per configuration and round")
    parser.add_argument("--actions", type=int, default=200, help="actions per configuration and round")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    learners = {name: filled_learner(name) for name in args.configs}
    times: dict[str, list[tuple[float, float, float]]] = {name: [] for name in args.configs}
    for _ in range(args.rounds):
        for name, learner in learners.items():
            times[name].append(time_round(learner, args.updates, args.actions))
    reference = statistics.median(t[0] for t in times[args.configs[0]])
    print("| configuration | parameters | TD terms per step | gradient step (ms) | ratio | act (ms) "
          "| 2 robots in one pass (ms) | ratio to 2 acts |")
    print("|---|---|---|---|---|---|---|---|")
    for name, learner in learners.items():
        cfg = learner.cfg
        terms = cfg.batch_size * (cfg.sequence_length if cfg.memory_size else 1)
        update = statistics.median(t[0] for t in times[name])
        act = statistics.median(t[1] for t in times[name])
        pair = statistics.median(t[2] for t in times[name])
        print(f"| `{name}` | {learner.online.parameter_count():,} | {terms} | {update:.1f} | "
              f"{update / reference:.2f} | {act:.2f} | {pair:.2f} | {pair / (2 * act):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

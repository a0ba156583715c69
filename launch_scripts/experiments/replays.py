"""Greedy in-process replays of a checkpoint on held-out arenas (pure, no ROS; experiments only).

``failure_modes.py`` sorts how the episodes end; ``eval_noise.py`` replays one evaluation under
physically invisible wheel-speed perturbations and measures how much of a greedy success rate is
decided by chaotic contacts rather than by the weights.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from launch_scripts.experiments.failures import REACHED, classify_episode
from sar_agent.dqn import DQNLearner
from sar_agent.envs import DirectEnv
from sar_agent.task import stalled
from sar_agent.trainer import EVAL_SEED_OFFSET, EVAL_STEP_LIMIT, FrameStack
from sar_msgs_py.epuck import WheelSpeeds


def checkpoint_parser(doc: str | None, episodes: int,
                      run_help: str = "run folder with checkpoint.pt") -> argparse.ArgumentParser:
    """The arguments every replay script takes: a run folder, how many held-out arenas, their seed."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help=run_help)
    parser.add_argument("--episodes", type=int, default=episodes)
    parser.add_argument("--eval-seed", type=int, default=EVAL_SEED_OFFSET)
    return parser


class WheelNoiseEnv(DirectEnv):
    """DirectEnv whose commanded wheel speeds are each scaled by a factor drawn uniformly from
    [1 - wheel_noise, 1] (never up: a speed at the motor limit would be clipped back), from the
    env's np_random, which reset(seed=...) seeds. Where a greedy policy pushes against a box its
    outcome can hinge on a few ulps; 1e-9 gives physically invisible variants of one evaluation,
    to measure that. 0 = the action table exactly, no draw."""

    def __init__(self, wheel_noise: float, **kwargs: object) -> None:
        if not (math.isfinite(wheel_noise) and 0.0 <= wheel_noise <= 0.1):
            raise ValueError(f"wheel_noise must be in [0, 0.1], got {wheel_noise!r}")
        super().__init__(**kwargs)
        self.wheel_noise = float(wheel_noise)

    def wheel_speeds(self, action: int) -> WheelSpeeds:
        wheels = super().wheel_speeds(action)
        if not self.wheel_noise:
            return wheels
        left, right = 1.0 - self.wheel_noise * self.np_random.random(2)
        return WheelSpeeds(wheels.left * float(left), wheels.right * float(right))


@dataclass(frozen=True)
class Replay:
    mode: str  # sar_agent.failures: reached, pushing, turning, pinned, wandering
    steps: int
    final_distance: float  # m
    stalled_steps: int  # steps after which the robot neither moved nor turned (task.stalled)

    @property
    def success(self) -> bool:
        return self.mode == REACHED


def replay_episode(env: DirectEnv, learner: DQNLearner, arena_seed: int, index: int,
                   step_limit: int = EVAL_STEP_LIMIT, seed: int | None = None) -> Replay:
    """One greedy episode in arena (arena_seed, index); ``seed`` seeds the env (its wheel noise)."""
    obs, info = env.reset(seed=seed, options={"arena_seed": arena_seed, "arena_index": index,
                                              "max_steps": step_limit})
    frames = FrameStack(learner.cfg.frame_stack)
    observation = frames.reset(obs)
    actions: list[int] = []
    positions: list[tuple[float, float]] = []
    pose, stalled_steps = info["pose"], 0
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = learner.act(observation, 0.0, first=not actions)
        obs, _, terminated, truncated, info = env.step(action)
        observation = frames.push(obs)
        actions.append(action)
        positions.append(info["pose"][:2])
        stalled_steps += stalled(pose, info["pose"])
        pose = info["pose"]
    mode = classify_episode(bool(info["success"]), actions, positions)
    return Replay(mode, len(actions), float(info["distance"]), stalled_steps)


@dataclass(frozen=True)
class OutcomeSpread:
    """Successes of one policy in R replicas of the same N arenas (``successes[r][i]``)."""

    successes: tuple[tuple[bool, ...], ...]

    def __post_init__(self) -> None:
        if not self.successes or len({len(row) for row in self.successes}) != 1 or not self.successes[0]:
            raise ValueError("successes must be R >= 1 rows of the same N >= 1 arenas")

    @classmethod
    def of(cls, successes: Sequence[Sequence[bool]]) -> OutcomeSpread:
        return cls(tuple(tuple(bool(s) for s in row) for row in successes))

    @property
    def arenas(self) -> int:
        return len(self.successes[0])

    @property
    def replica_rates(self) -> list[float]:
        return [sum(row) / self.arenas for row in self.successes]

    @property
    def arena_counts(self) -> list[int]:
        """Per arena, how many replicas reached the victim."""
        return [sum(column) for column in zip(*self.successes)]

    @property
    def arena_frequencies(self) -> list[float]:
        """Per arena, the fraction of replicas that reached the victim: p_i."""
        return [count / len(self.successes) for count in self.arena_counts]

    @property
    def mean_rate(self) -> float:
        return sum(self.arena_frequencies) / self.arenas

    @property
    def undecided_indices(self) -> list[int]:
        """Arenas where the replicas disagree: the outcome there is not fixed by the weights."""
        return [i for i, count in enumerate(self.arena_counts) if 0 < count < len(self.successes)]

    @property
    def undecided_arenas(self) -> int:
        return len(self.undecided_indices)

    @property
    def perturbation_se(self) -> float:
        """Standard error of one N-arena greedy rate from the perturbations alone, with each arena
        an independent Bernoulli(p_i): sqrt(sum p_i (1 - p_i)) / N. Same weights, same arenas."""
        return math.sqrt(sum(p * (1.0 - p) for p in self.arena_frequencies)) / self.arenas

    @property
    def binomial_se(self) -> float:
        """The usual sqrt(p (1 - p) / N) at the mean rate: arenas drawn afresh as well."""
        p = self.mean_rate
        return math.sqrt(p * (1.0 - p) / self.arenas)

"""``RescueEnv``: what every env of the rescue task offers a trainer (pure, no ROS).

The Gymnasium API plus ``step_async`` / ``step_wait`` (as SB3's ``VecEnv``), so a trainer can start
a step, learn while the world moves, then collect the result; ``step`` is the two in a row. The
rest has defaults that suit an env whose world cannot be lost: a world that can be (a simulator
process, a robot over ROS) overrides ``available`` and ``reconnect``, and raises
``sar_agent.envs.SimulatorLost`` from ``reset`` or ``step_wait`` when it is.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np

Observation = np.ndarray  # HxWx3 uint8 camera image
StepResult = tuple[Observation, float, bool, bool, dict[str, Any]]  # obs, reward, terminated, truncated, info


class RescueEnv(gym.Env, ABC):
    """One world of the rescue task: ``DirectEnv`` (in-process), ``ProcessEnv`` (a process of its
    own), ``RosEnv`` (a simulator's or robot's topics)."""

    robot_name: str = ""  # for logs: which robot (a ROS namespace); '' = the trainer numbers it

    @abstractmethod
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observation, dict[str, Any]]:
        """Builds the episode's arena; returns its first observation and info. An implementation
        calls ``super().reset(seed=seed)`` first, which seeds ``np_random`` and returns nothing (as
        Gymnasium's own ``Env.reset``, which it calls)."""
        super().reset(seed=seed, options=options)

    @abstractmethod
    def step_async(self, action: int) -> None:
        """Starts ``action`` and returns at once (the world moves while the caller learns)."""

    @abstractmethod
    def step_wait(self) -> StepResult:
        """The result of the action ``step_async`` started."""

    def step(self, action: int) -> StepResult:
        self.step_async(action)
        return self.step_wait()

    def available(self) -> bool:
        """Whether the world seems to be there, a quick look before a lost one is tried again."""
        return True

    def reconnect(self) -> None:
        """Forget a lost world; the next ``reset`` starts on whatever answers now."""

    @property
    def stamp_ns(self) -> int:
        """Sim time of the latest observation (0: the env keeps no clock)."""
        return 0

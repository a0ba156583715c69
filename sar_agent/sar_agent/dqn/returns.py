"""n-step returns: env steps in, n-step transitions out to the replay buffer."""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple

import numpy as np
import torch

from sar_agent.replay import ReplayBuffer


class PendingStep(NamedTuple):
    """A step whose n-step return is still being accumulated."""

    obs: np.ndarray
    action: int
    reward: float  # already less step_cost and multiplied by reward_scale
    aux_target: np.ndarray | None = None  # the observation's auxiliary targets (aux_weight > 0)
    demonstration: bool = False  # the teacher's step (DQNConfig.demo_episodes)
    teacher_action: int = -1  # the planner's label for obs (DQNConfig.teacher_labels); -1: none


class NStepReturns:
    """Turns env steps into n-step transitions for the replay buffer.

    A step waits until n steps follow it (then its return is the discounted sum of their rewards,
    bootstrapped from the last next observation) or its episode ends (terminated: no bootstrap;
    truncated or broken off: bootstrapped).
    """

    def __init__(self, n: int, gamma: float, replay: ReplayBuffer) -> None:
        self.n, self.gamma, self.replay = n, gamma, replay
        self.pending: deque[PendingStep] = deque()
        self.last_next_obs: np.ndarray | None = None
        self.last_stored = -1  # global replay index of this episode's latest stored step (-1: none yet)

    def add(self, step: PendingStep, next_obs: np.ndarray, terminated: bool, truncated: bool) -> None:
        self.pending.append(step)
        self.last_next_obs = np.array(next_obs, dtype=np.uint8)
        if terminated:
            self.flush(bootstrap=False)
        elif truncated:
            self.flush(bootstrap=True)
        elif len(self.pending) == self.n:
            self._emit_oldest(bootstrap=True)

    def flush(self, bootstrap: bool) -> None:
        while self.pending:
            self._emit_oldest(bootstrap)
        self.last_next_obs = None
        self.last_stored = -1

    def _emit_oldest(self, bootstrap: bool) -> None:
        """Store the oldest pending step's return over all steps pending after it."""
        assert self.last_next_obs is not None
        discounted_return = sum(step.reward * self.gamma**k for k, step in enumerate(self.pending))
        discount = self.gamma ** len(self.pending) if bootstrap else 0.0
        oldest = self.pending.popleft()
        self.replay.add(oldest.obs, oldest.action, discounted_return, self.last_next_obs, discount, oldest.aux_target,
                        previous=self.last_stored, demonstration=oldest.demonstration,
                        teacher_action=oldest.teacher_action)
        self.last_stored = self.replay.total_added - 1

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": [{"obs": torch.from_numpy(step.obs.copy()), "action": step.action, "reward": step.reward,
                       **({} if step.aux_target is None else {"aux_target": torch.from_numpy(step.aux_target.copy())}),
                       **({"demonstration": True} if step.demonstration else {}),
                       **({"teacher_action": step.teacher_action} if step.teacher_action >= 0 else {})}
                      for step in self.pending],
            "last_next_obs": None if self.last_next_obs is None else torch.from_numpy(self.last_next_obs.copy()),
            "last_stored": self.last_stored,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pending = deque(PendingStep(step["obs"].numpy().copy(), int(step["action"]), float(step["reward"]),
                                         step["aux_target"].numpy().copy() if "aux_target" in step else None,
                                         bool(step.get("demonstration", False)),
                                         int(step.get("teacher_action", -1)))
                             for step in state["steps"])
        last = state["last_next_obs"]
        self.last_next_obs = None if last is None else last.numpy().copy()
        self.last_stored = int(state.get("last_stored", -1))  # absent from states that predate sequences

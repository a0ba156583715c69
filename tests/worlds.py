"""Worlds for tests of faults (no ROS): a DirectEnv that is lost where a test says."""

from __future__ import annotations

from sar_agent.envs import DirectEnv, SimulatorLost


class LosingEnv(DirectEnv):
    """DirectEnv whose world is lost once at each (episode, step) of ``lose_at`` (step 0: the reset)."""

    def __init__(self, lose_at: list[tuple[int, int]] = (), unavailable_for: int = 0) -> None:
        super().__init__()
        self.lose_at = list(lose_at)
        self.unavailable_for = unavailable_for  # answers "not available" this many times after a loss
        self._unavailable = 0
        self.reconnects = 0
        self.episodes_run: list[int] = []
        self._episode, self._steps = -1, 0

    def _lose_if_due(self) -> None:
        if (self._episode, self._steps) in self.lose_at:
            self.lose_at.remove((self._episode, self._steps))
            self._unavailable = self.unavailable_for
            raise SimulatorLost(f"lost at episode {self._episode} step {self._steps}")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._episode, self._steps = int(options["arena_index"]), 0
        self.episodes_run.append(self._episode)
        self._lose_if_due()
        return super().reset(seed=seed, options=options)

    def step_wait(self):
        self._steps += 1
        self._lose_if_due()
        return super().step_wait()

    def available(self) -> bool:
        if self._unavailable:
            self._unavailable -= 1
            return False
        return True

    def reconnect(self) -> None:
        self.reconnects += 1

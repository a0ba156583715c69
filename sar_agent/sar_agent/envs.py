"""``DirectEnv``: the rescue task on an in-process ``sar_sim`` world, no ROS (the learner's seam).

Both this and ``RosEnv`` offer the Gymnasium API plus ``step_async`` / ``step_wait`` (as SB3's
VecEnv), so a trainer can start a step, learn while the world moves, then collect the result: the
contract of ``sar_agent.env_contract.RescueEnv``, which both subclass.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np

from sar_agent.env_contract import Observation, RescueEnv, StepResult
from sar_agent.task import ACTIONS, EpisodeTracker, TaskConfig
from sar_msgs_py.epuck import WheelSpeeds
from sar_sim.arena import generate_arena
from sar_sim.config import SimConfig
from sar_sim.randomization import randomization_named
from sar_sim.world import World, appearance_for


class SimulatorLost(RuntimeError):
    """The world stopped answering part-way through an episode: its simulator (or a robot's
    driver) died, restarted (its clock jumped back) or went silent. The episode cannot be
    finished; a trainer redoes it from its start once the world is back (``Runner``)."""


def observation_space(height: int, width: int) -> gym.spaces.Box:
    return gym.spaces.Box(low=0, high=255, shape=(height, width, 3), dtype=np.uint8)


# The simulator's string parameters an episode's options set, in the order they are sent.
ARENA_SETTINGS = ("layout", "randomization", "shift")


def arena_settings(options: dict[str, Any] | None) -> tuple[str, str, str]:
    """``options={"layout": name, "randomization": name, "shift": name}``: where the episode's victim
    and robot go (sar_sim.arena.LAYOUTS) and how its arena looks; '' for each one the options leave
    unset: the simulator's own (the paper's layout, its own randomization, no shift)."""
    options = options or {}
    layout, randomization, shift = (str(options.get(name, "")) for name in ARENA_SETTINGS)
    return layout, randomization, shift


def task_for_episode(task: TaskConfig, options: dict[str, Any] | None) -> TaskConfig:
    """``options={"max_steps": n}`` sets the episode's step limit (1000 training, 400 evaluation)."""
    if options and "max_steps" in options:
        return replace(task, max_steps=int(options["max_steps"]))
    return task


class ArenaSequence:
    """Which arena the next reset builds: (arena_seed, arena_index), Gymnasium seed semantics.

    ``reset(seed=s)`` restarts the sequence at arena 0 of seed s; ``options={"arena_seed": s,
    "arena_index": k}`` asks for one arena exactly (how a resumable trainer picks episode k's arena);
    a plain ``reset()`` takes the next arena of the current sequence.
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed, self.next_index = seed, 0

    def choose(self, seed: int | None, options: dict[str, Any] | None) -> tuple[int, int]:
        options = options or {}
        if seed is not None:
            self.seed, self.next_index = int(seed), 0
        if "arena_seed" in options:
            self.seed = int(options["arena_seed"])
        if "arena_index" in options:
            self.next_index = int(options["arena_index"])
        chosen = (self.seed, self.next_index)
        self.next_index += 1
        return chosen


class DirectEnv(RescueEnv):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, sim_config: SimConfig | None = None, task_config: TaskConfig | None = None,
                 render_mode: str | None = None) -> None:
        self.sim_config = sim_config or SimConfig()
        self.task_config = task_config or TaskConfig()
        self.render_mode = render_mode
        self.observation_space = observation_space(self.sim_config.image_height, self.sim_config.image_width)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self._world = World(self.sim_config)
        self._arenas = ArenaSequence()
        self._tracker: EpisodeTracker | None = None
        self._pending_action: int | None = None
        self._last_obs: Observation | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observation, dict[str, Any]]:
        super().reset(seed=seed)
        arena_seed, arena_index = self._arenas.choose(seed, options)
        layout_name, randomization, shift = arena_settings(options)
        layout = generate_arena(self.sim_config.arena, arena_seed, arena_index, layout_name)
        self._world.reset(layout, appearance_for(self.sim_config, arena_seed, arena_index,
                                                 randomization_named(randomization) if randomization else None,
                                                 shift))
        self._tracker = EpisodeTracker(task_for_episode(self.task_config, options), self._robot_xy(),
                                       self._world.victim_xy())
        self._last_obs = self._world.render()
        return self._last_obs, self._info(arena_seed, arena_index)

    def step_async(self, action: int) -> None:
        if self._tracker is None:
            raise RuntimeError("reset() must be called before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._pending_action = int(action)

    def step_wait(self) -> StepResult:
        if self._pending_action is None or self._tracker is None:
            raise RuntimeError("step_wait() without step_async()")
        self._world.step(self.wheel_speeds(self._pending_action))
        self._pending_action = None
        outcome = self._tracker.update(self._robot_xy(), self._world.victim_xy())
        self._last_obs = self._world.render()
        layout = self._world.layout
        info = self._info(layout.seed, layout.index) if layout else {}
        info["collision"] = self._world.in_contact()
        return self._last_obs, outcome.reward, outcome.success, outcome.truncated, info

    @property
    def stamp_ns(self) -> int:
        """Sim time of the latest observation. Not in ``info``: the world's clock keeps running
        across resets, and a seeded episode must give the same info every time (Gymnasium)."""
        return self._world.sim_time_ns

    def render(self) -> Observation | None:
        return None if self._last_obs is None else self._last_obs.copy()

    def close(self) -> None:
        self._world.close()

    def wheel_speeds(self, action: int) -> WheelSpeeds:
        """The wheel speeds an action commands (the action table's; a subclass may perturb them)."""
        return ACTIONS[action].wheels

    def _robot_xy(self) -> tuple[float, float]:
        state = self._world.robot_state()
        return state.x, state.y

    def _info(self, arena_seed: int, arena_index: int) -> dict[str, Any]:
        state = self._world.robot_state()
        assert self._tracker is not None
        return {"distance": self._tracker.distance, "success": self._tracker.success,
                "arena_seed": arena_seed, "arena_index": arena_index,
                "pose": (state.x, state.y, state.yaw), "victim": self._world.victim_xy()}

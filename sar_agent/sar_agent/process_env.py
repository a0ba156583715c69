"""A ``DirectEnv`` in a process of its own: several in-process worlds that step in parallel (pure, no ROS).

``Runner`` steps a list of them exactly like a list of robots over ROS: ``step_async`` sends the
action and returns, ``step_wait`` takes the answer, so N worlds simulate at once on N cores. A
worker that dies (killed, out of memory) is a lost world (``SimulatorLost``): the round runs again
on the others, and ``reconnect`` starts a new worker.

    envs = [ProcessEnv() for _ in range(2)]
    Runner(envs, RunConfig(...), dqn).execute()
"""

from __future__ import annotations

import multiprocessing
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np

from sar_agent.env_contract import RescueEnv, StepResult
from sar_agent.envs import DirectEnv, SimulatorLost, observation_space
from sar_agent.task import ACTIONS, TaskConfig
from sar_sim.config import SimConfig

ANSWER_TIMEOUT_SEC = 60.0  # wall s for a reset or step: far beyond one (docs/benchmarks.md), for a swapping machine


def _serve(connection: Connection, sim_config: SimConfig, task_config: TaskConfig) -> None:
    """The worker: one DirectEnv, driven over the pipe until it closes."""
    env = DirectEnv(sim_config, task_config)
    try:
        while True:
            try:
                command, argument = connection.recv()
            except EOFError:
                return
            if command == "close":
                return
            try:
                if command == "reset":
                    answer: Any = env.reset(**argument)
                else:
                    answer = env.step(argument)
                connection.send(("ok", answer, env.stamp_ns))
            except Exception as error:  # noqa: BLE001 - the parent raises it, with the worker's message
                connection.send(("error", f"{type(error).__name__}: {error}", env.stamp_ns))
    finally:
        env.close()
        connection.close()


class ProcessEnv(RescueEnv):
    metadata = {"render_modes": []}

    def __init__(self, sim_config: SimConfig | None = None, task_config: TaskConfig | None = None,
                 robot_name: str = "") -> None:
        self.sim_config = sim_config or SimConfig()
        self.task_config = task_config or TaskConfig()
        self.robot_name = robot_name
        self.observation_space = observation_space(self.sim_config.image_height, self.sim_config.image_width)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self._stamp_ns = 0  # sim time of the latest observation (as DirectEnv.stamp_ns)
        self._context = multiprocessing.get_context("spawn")  # no fork of a parent that runs torch threads
        self._connection: Connection | None = None
        self._process: multiprocessing.process.BaseProcess | None = None
        self._waiting = False
        self._start()

    def _start(self) -> None:
        parent, child = self._context.Pipe()
        self._process = self._context.Process(target=_serve, args=(child, self.sim_config, self.task_config),
                                              daemon=True, name="sar-world")
        self._process.start()
        child.close()
        self._connection, self._waiting = parent, False

    def _send(self, command: str, argument: Any) -> None:
        try:
            self._connection.send((command, argument))
        except (OSError, ValueError) as error:
            raise SimulatorLost(f"the world's process is gone ({error})") from error

    def _answer(self) -> Any:
        try:
            if not self._connection.poll(ANSWER_TIMEOUT_SEC):
                raise SimulatorLost(f"no answer from the world's process in {ANSWER_TIMEOUT_SEC:.0f} s")
            status, answer, self._stamp_ns = self._connection.recv()
        except (EOFError, OSError) as error:
            raise SimulatorLost(f"the world's process died (exit code {self._process.exitcode})") from error
        if status == "error":
            raise RuntimeError(f"in the world's process: {answer}")
        return answer

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._send("reset", {"seed": seed, "options": options})
        return self._answer()

    def step_async(self, action: int) -> None:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._send("step", int(action))
        self._waiting = True

    def step_wait(self) -> StepResult:
        if not self._waiting:
            raise RuntimeError("step_wait() without step_async()")
        self._waiting = False
        return self._answer()

    @property
    def stamp_ns(self) -> int:
        return self._stamp_ns

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def reconnect(self) -> None:
        """A new worker in place of a dead (or stuck) one: so the world is always available (the
        base's ``available``), for this starts a new one."""
        self._stop()
        self._start()

    def _stop(self) -> None:
        if self._process is None:
            return
        if self._process.is_alive():
            try:
                self._connection.send(("close", None))
            except (OSError, ValueError):
                pass
            self._process.join(5.0)
            if self._process.is_alive():
                self._process.kill()
                self._process.join()
        self._connection.close()
        self._process = None

    def close(self) -> None:
        self._stop()

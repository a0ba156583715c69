"""``RosEnv``: the rescue task over the simulator's (or a real e-puck's) ROS 2 topics.

Same Gymnasium API as ``DirectEnv``. Its observation topics are taken by the calling (training)
thread itself through a ``SubscriptionWaiter`` (no executor turn and no thread hand-off per
message: see ``sar_msgs_py.waiting``); its service clients and the arena markers need the node
to be spun by someone else, in a background thread.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from sar_agent.env_contract import Observation, RescueEnv, StepResult
from sar_agent.envs import ArenaSequence, SimulatorLost, arena_settings, observation_space, task_for_episode
from sar_agent.ros.camera import CameraCheck
from sar_agent.ros.commands import CommandPublisher
from sar_agent.ros.config import MANUAL_RESET_MODE, MessageTap, RosEnvConfig
from sar_agent.ros.graph import GraphGuard
from sar_agent.ros.intake import ObservationIntake
from sar_agent.ros.pairing import StampedObservation
from sar_agent.ros.shutdown import ensure_running
from sar_agent.ros.simulator import SimulatorClient
from sar_agent.task import ACTIONS, EpisodeTracker, TaskConfig
from sar_msgs_py.epuck import STOPPED
from sar_msgs_py.graph_cache import GRAPH_REFRESH_PERIOD
from sar_msgs_py.names import LOCKSTEP


class RosEnv(RescueEnv):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, node: Node, config: RosEnvConfig | None = None, task_config: TaskConfig | None = None,
                 tap: MessageTap | None = None, robot_name: str = "") -> None:
        self.node = node
        self.robot_name = robot_name or node.get_namespace()  # for logs: which robot (its namespace)
        self.config = config or RosEnvConfig()
        self.task_config = task_config or TaskConfig()
        self.observation_space = observation_space(self.config.image_height, self.config.image_width)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.counters: Counter[str] = Counter()  # shared by the parts below; the agent's status reports them
        self._arenas = ArenaSequence()
        self._tracker: EpisodeTracker | None = None
        self._awaited_after_ns = -1
        self._awaited_from_ns = 0
        self._arena = (0, 0)
        self._stamp_ns = 0  # sim time of the latest observation returned (not in info: see DirectEnv)
        # Created in this order: observation subscriptions, command publisher, service clients.
        self._intake = ObservationIntake(node, self.config, self.counters, tap)
        self._commands = CommandPublisher(node, self.config, self.counters, tap)
        self._simulator = SimulatorClient(node, self.config, self.counters)
        self._graph = GraphGuard(node, self.config, self._commands.publisher)

    @property
    def stamp_ns(self) -> int:
        return self._stamp_ns

    @property
    def camera(self) -> CameraCheck | None:
        """From the first camera_info, if the robot sends one."""
        return self._intake.camera

    @property
    def last_markers(self) -> MarkerArray | None:
        return self._intake.last_markers

    # --- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observation, dict[str, Any]]:
        super().reset(seed=seed)
        self._arena = self._arenas.choose(seed, options)
        self._graph.check_alone()
        if self.config.reset_mode == MANUAL_RESET_MODE:
            first_stamp = self._wait_for_manual_reset()
        else:
            first_stamp = self._simulator.reset(self._arena, arena_settings(options))
        observation = self._intake.wait_for(lambda o: o.stamp_ns >= first_stamp, self.config.observation_timeout)
        if observation is None:
            raise SimulatorLost(f"no observation after reset within {self.config.observation_timeout} s")
        self._tracker = EpisodeTracker(task_for_episode(self.task_config, options), observation.robot_pose[:2],
                                       observation.victim_xy)
        self._commands.wait_for_subscriber()
        self._awaited_after_ns = self._stamp_ns = observation.stamp_ns
        return observation.image, self._info(observation)

    def available(self) -> bool:
        """Whether the simulator seems to be there (its reset service and camera on the graph): a
        quick look, no waiting, before a lost robot is tried again."""
        ensure_running(self.node.context)
        return self._simulator.answers() and self._graph.has_camera()

    def reconnect(self) -> None:
        """Forget the lost world: what it left queued, its clock, the appearance it was set to.
        The next ``reset`` then starts on whatever simulator answers now."""
        self._intake.forget()
        self._simulator.forget_settings()
        self._tracker = None
        self.counters["reconnects"] += 1

    def _wait_for_manual_reset(self) -> int:
        """Stops the robot and waits for ~/episode_ready; returns the stamp the episode starts after
        (observations older than the call show the robot before it was put in place)."""
        # The stop must reach the driver: a command sent before discovery has matched its
        # subscription is lost, and the robot would roll on while the operator places it.
        self._commands.wait_for_subscriber()
        self._commands.send(STOPPED, self._intake.pairing.latest_stamp_ns)
        self._simulator.wait_for_episode_ready()
        # What queued up while the robot was carried shows it before it was in place: take it all,
        # and start after the newest stamp seen so far.
        self._intake.take_queued()
        return self._intake.pairing.newest_stamp_ns + 1

    def step_async(self, action: int) -> None:
        if self._tracker is None:
            raise RuntimeError("reset() must be called before step()")
        ensure_running(self.node.context)  # Ctrl-C: a shutdown, before a graph query fails on the dead context
        if self.config.mode == LOCKSTEP:
            self._graph.check_sole_commander()  # a cached count: no graph query per step
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        latest = self._intake.pairing.latest_stamp_ns
        self._awaited_from_ns = latest + int(round(self.config.control_period * 1e9))
        self._commands.send(ACTIONS[int(action)].wheels, latest)

    def step_wait(self) -> StepResult:
        if self._tracker is None:
            raise RuntimeError("step_wait() without step_async()")
        if self.config.mode == LOCKSTEP:
            after = self._awaited_after_ns
            observation = self._wait_lockstep(lambda o: o.stamp_ns > after)
        else:
            start = self._awaited_from_ns
            observation = self._intake.wait_for(lambda o: o.stamp_ns >= start, self.config.observation_timeout)
        if observation is None:
            self.counters["observation_timeouts"] += 1
            raise SimulatorLost(f"no observation within {self.config.observation_timeout} s of a command")
        self._awaited_after_ns = self._stamp_ns = observation.stamp_ns
        outcome = self._tracker.update(observation.robot_pose[:2], observation.victim_xy)
        return observation.image, outcome.reward, outcome.success, outcome.truncated, self._info(observation)

    def _wait_lockstep(self, predicate: Callable[[StampedObservation], bool]) -> StampedObservation | None:
        """An observation late by a graph refresh period may mean a second commander that the
        cached count did not show yet (sim_node then steps for nobody): the graph is asked, and
        GraphConflict says so with the remedy; else the wait goes on to observation_timeout."""
        timeout = self.config.observation_timeout
        first_wait = min(timeout, GRAPH_REFRESH_PERIOD)
        observation = self._intake.wait_for(predicate, first_wait)
        if observation is not None or first_wait >= timeout:
            return observation
        self._graph.check_sole_commander(fresh=True)
        return self._intake.wait_for(predicate, timeout - first_wait)

    def _info(self, observation: StampedObservation) -> dict[str, Any]:
        tracker = self._tracker
        distance = tracker.distance if tracker else math.dist(observation.robot_pose[:2], observation.victim_xy)
        return {"distance": distance, "success": bool(tracker.success) if tracker else False,
                "arena_seed": self._arena[0], "arena_index": self._arena[1], "pose": observation.robot_pose,
                "victim": observation.victim_xy}

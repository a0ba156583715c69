"""The agent's live state on the graph, for plots and recorders: ``agent/step`` for every step,
``agent/episode`` once the checkpoint holds an episode, and ``agent/status`` once a second. Each is a
diagnostic_msgs/DiagnosticArray whose status names and keys ``sar_msgs_py.names`` fixes.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from sar_agent.ros_env import RosEnv, publish
from sar_agent.trainer import EpisodeRecord, StepRecord
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import seconds_to_time

STATUS_PERIOD_SEC = 1.0  # agent/status


def diagnostics(name: str, keys: tuple[str, ...], values: dict[str, Any], stamp_ns: int) -> DiagnosticArray:
    """One OK status named ``name`` with ``values`` of ``keys`` in that order, stamped ``stamp_ns``."""
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name)
    status.values = [KeyValue(key=k, value=str(values[k])) for k in keys]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = seconds_to_time(stamp_ns / 1e9)
    return msg


def step_message(record: StepRecord, robot: str) -> DiagnosticArray:
    """agent/step; ``robot``: the robot's namespace ('' for the single robot in the node's namespace)."""
    values = {"mode": record.mode, "episode": record.episode, "step": record.step, "action": record.action,
              "reward": f"{record.reward:.6f}", "epsilon": f"{record.epsilon:.4f}",
              "q_values": ",".join(f"{q:.5f}" for q in record.q_values),
              "distance": f"{record.distance:.5f}", "robot": robot}
    return diagnostics(names.STEP_STATUS_NAME, names.STEP_KEYS, values, record.stamp_ns)


def episode_message(record: EpisodeRecord, robot: str, stamp_ns: int) -> DiagnosticArray:
    """agent/episode, stamped with the episode's last observation; ``robot`` as for ``step_message``."""
    values = {"mode": record.mode, "part": record.part, "episode": record.episode, "steps": record.steps,
              "success": int(record.success), "return": f"{record.episode_return:.6f}",
              "epsilon": f"{record.epsilon:.4f}", "loss": f"{record.loss:.6f}",
              "arena_seed": record.arena_seed, "arena_index": record.arena_index,
              "steps_per_second": f"{record.steps_per_second:.2f}", "wall_time": f"{record.wall_time:.3f}",
              "shift": record.shift, "robot": robot, "layout": record.layout}
    return diagnostics(names.EPISODE_STATUS_NAME, names.EPISODE_KEYS, values, stamp_ns)


def status_message(mode: str, robot_profile: str, episodes_done: Mapping[str, int],
                   envs: Sequence[RosEnv]) -> DiagnosticArray:
    """agent/status: what the envs counted (frames, rejected messages, timeouts, commands), the first
    robot's camera check (WARN if its camera is unlike the trained one), and episodes done."""
    values: dict[str, Any] = {**{f"episodes_{done}": n for done, n in episodes_done.items()},
                              "robot_profile": robot_profile}
    for env in envs:  # several robots: each one's counters under its namespace
        values.update({f"{env.robot_name}/{k}" if len(envs) > 1 else k: v for k, v in env.counters.items()})
    camera = envs[0].camera
    if camera is not None:
        values.update(camera=f"{camera.width}x{camera.height}", camera_fov=f"{camera.cropped_fov:.3f}")
    status = DiagnosticStatus(level=DiagnosticStatus.WARN if camera and camera.warnings() else DiagnosticStatus.OK,
                              name=names.STATUS_NAME, message=mode)
    status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(values.items())]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = seconds_to_time(max(env.stamp_ns for env in envs) / 1e9)
    return msg


class LiveState:
    """The three publishers of ``node``, the episodes done per mode, and each finished episode's
    message until the checkpoint holds it (a broken round runs its episodes again)."""

    def __init__(self, node: Node, mode: str, robot_profile: str) -> None:
        self._context = node.context  # may be shut down from outside
        self._mode, self._robot_profile = mode, robot_profile
        self._step_pub = node.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STEP, qos.AGENT_STATE_QOS)
        self._episode_pub = node.create_publisher(DiagnosticArray, names.TOPIC_AGENT_EPISODE, qos.AGENT_STATE_QOS)
        self._status_pub = node.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STATUS, qos.AGENT_STATE_QOS)
        self.episodes_done: Counter[str] = Counter()
        self._episode_messages: dict[tuple[str, int], DiagnosticArray] = {}  # finished, until checkpointed

    def publish_step(self, record: StepRecord, robot: str) -> DiagnosticArray:
        """agent/step at once; the message, for the bag."""
        msg = step_message(record, robot)
        publish(self._step_pub, msg, self._context)
        return msg

    def hold_episode(self, record: EpisodeRecord, robot: str, stamp_ns: int) -> DiagnosticArray:
        """agent/episode's message, held until ``publish_episode``; the message, for the bag."""
        msg = episode_message(record, robot, stamp_ns)
        self._episode_messages[(record.mode, record.episode)] = msg
        return msg

    def publish_episode(self, record: EpisodeRecord) -> None:
        """agent/episode, once the checkpoint holds the episode."""
        msg = self._episode_messages.pop((record.mode, record.episode), None)
        if msg is not None:
            publish(self._episode_pub, msg, self._context)
        self.episodes_done[record.mode] += 1

    def publish_status(self, envs: Sequence[RosEnv]) -> None:
        """agent/status; a robot's problems show here while it runs."""
        msg = status_message(self._mode, self._robot_profile, self.episodes_done, envs)
        try:
            self._status_pub.publish(msg)
        except Exception:  # noqa: BLE001 - a context shut down under the timer: the status is not worth an error
            pass

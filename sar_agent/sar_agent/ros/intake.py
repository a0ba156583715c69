"""``ObservationIntake``: the observation topics of ``RosEnv``, validated, recorded and paired.

Its observation topics are taken by the calling (training) thread itself through a
``SubscriptionWaiter`` (no executor turn and no thread hand-off per message: see
``sar_msgs_py.waiting``); camera_info and the arena markers go through the node's background
executor. Every observation message takes one path (``_take``): a bad one is counted, logged
(throttled) and dropped; a good one has its clock checked, goes to the tap, then to the pairing.
"""

from __future__ import annotations

import functools
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from visualization_msgs.msg import MarkerArray

from sar_agent.envs import SimulatorLost
from sar_agent.ros.camera import CameraCheck, check_camera
from sar_agent.ros.config import RAW, MessageTap, RosEnvConfig
from sar_agent.ros.pairing import ObservationPairing, StampedObservation
from sar_agent.ros.shutdown import ensure_running
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import (
    MessageError,
    compressed_image_to_input,
    image_to_input,
    pose_to_xy_yaw,
    time_to_nanoseconds,
)
from sar_msgs_py.waiting import SubscriptionWaiter, WaiterOnlyGroup


@dataclass(frozen=True)
class _Stream:
    """One observation topic: what its messages hold, and where that goes."""

    role: str  # sar's name of the topic: its counters, its clock, the tap's topic
    convert: Callable[[Any], Any]  # the message's content; MessageError for a bad message
    deliver: Callable[[int, Any], None]  # (stamp_ns, content) to the pairing
    clocked: bool = True  # its stamps must not go back (a victim's pose may be latched, however old)
    counter: str = ""  # counted for each message past the clock check


class ObservationIntake:
    def __init__(self, node: Node, config: RosEnvConfig, counters: Counter[str], tap: MessageTap | None) -> None:
        self.node, self.config, self.counters = node, config, counters
        self.camera: CameraCheck | None = None  # from the first camera_info, if the robot sends one
        self.last_markers: MarkerArray | None = None
        self._tap = tap
        self._discarding = False  # reconnect() drains what the lost world left queued
        logger = node.get_logger()
        self.pairing = ObservationPairing(config.resolved_sync, config.pose_max_age, counters,
                                          lambda line: logger.warn(line, throttle_duration_sec=5.0), config.odom_topic)
        self._decode = image_to_input if config.image_transport == RAW else compressed_image_to_input
        self._subscribe()

    def _subscribe(self) -> None:
        node, cfg, pairing = self.node, self.config, self.pairing
        group = WaiterOnlyGroup()  # taken in the calling thread by self._waiter, never by an executor
        image_type = Image if cfg.image_transport == RAW else CompressedImage
        # Poses first: one take_all then pairs an image with poses at least as new (latest sync).
        streams = [
            (Odometry, cfg.odom_topic, _Stream(names.TOPIC_ODOM, _robot_pose, pairing.add_robot_pose)),
            (PoseStamped, cfg.victim_topic, _Stream(names.TOPIC_VICTIM_POSE, _victim_xy, pairing.add_victim,
                                                    clocked=False)),
            (image_type, cfg.subscribed_image_topic, _Stream(names.TOPIC_IMAGE, self._frame, pairing.add_image,
                                                             counter="frames"))]
        self._waiter = SubscriptionWaiter(node.context, [
            node.create_subscription(msg_type, topic, functools.partial(self._take, stream), qos.SENSOR_QOS,
                                     callback_group=group) for msg_type, topic, stream in streams])
        node.create_subscription(MarkerArray, names.TOPIC_ARENA_MARKERS, self._on_markers, qos.LATCHED_QOS)
        self._camera_info_sub = node.create_subscription(CameraInfo, cfg.camera_info_topic, self._on_camera_info,
                                                         qos.SENSOR_QOS)

    # --- the one path of an observation message ---------------------------------------------
    def _take(self, stream: _Stream, msg: Any) -> None:
        """An image, odometry or victim pose: validated here, at the boundary, then paired."""
        if self._discarding:
            return
        try:
            content = stream.convert(msg)
        except MessageError as error:
            return self._reject(stream.role, error)
        stamp = time_to_nanoseconds(msg.header.stamp)
        if stream.clocked and not self.pairing.note_stamp(stream.role, stamp):
            return
        if stream.counter:
            self.counters[stream.counter] += 1
        self._emit(stream.role, msg, stamp)
        stream.deliver(stamp, content)

    def _frame(self, msg: Image | CompressedImage) -> np.ndarray:
        """Any size and encoding: decoded, cropped to the policy's aspect and area-resized
        (sar_msgs_py.images.fit, the simulator's own downsampling)."""
        return self._decode(msg, self.config.image_height, self.config.image_width)

    def _reject(self, role: str, error: Exception) -> None:
        self.counters[f"rejected_{role}"] += 1
        self.node.get_logger().warn(f"dropped {role} ({self.counters[f'rejected_{role}']} so far): {error}",
                                    throttle_duration_sec=2.0)

    def _emit(self, topic: str, msg: Any, stamp_ns: int) -> None:
        if self._tap is not None:
            self._tap(topic, msg, stamp_ns)

    # --- through the background executor -----------------------------------------------------
    def _on_camera_info(self, msg: CameraInfo) -> None:
        """The first camera_info only: says once if the robot's camera is not the trained one."""
        if self.camera is not None:
            return
        self.camera = check_camera(msg, self.config)
        if self.camera is None:
            self.counters["rejected_camera_info"] += 1
            return
        # Read once: a robot sends camera_info with every frame, and taking each one would wake the
        # background executor and deserialize a message per step and robot for nothing.
        self.node.destroy_subscription(self._camera_info_sub)
        for line in self.camera.warnings():
            self.node.get_logger().warn(line)

    def _on_markers(self, msg: MarkerArray) -> None:
        self.last_markers = msg
        stamp = time_to_nanoseconds(msg.markers[-1].header.stamp) if msg.markers else 0
        self._emit(names.TOPIC_ARENA_MARKERS, msg, stamp)

    # --- waiting -------------------------------------------------------------------------------
    def wait_for(self, predicate: Callable[[StampedObservation], bool], timeout: float
                 ) -> StampedObservation | None:
        """The newest observation once it satisfies ``predicate``; None after ``timeout`` s of wall
        time; SimulatorLost once a topic's clock jumped back."""
        start = time.monotonic()
        deadline, poll_end = start + timeout, start + self.config.observation_poll_period
        while True:
            ensure_running(self.node.context)
            if self.pairing.clock_jump:
                raise SimulatorLost(self.pairing.clock_jump)
            latest = self.pairing.latest
            if latest is not None and predicate(latest):
                return latest
            now = time.monotonic()
            remaining = deadline - now
            if remaining <= 0:
                return None
            try:
                self._waiter.spin_once(min(remaining, 0.1), max(0.0, poll_end - now))
            except Exception:  # the rcl wait fails once the context is shut down (Ctrl-C): not a failure
                ensure_running(self.node.context)
                raise

    def take_queued(self) -> None:
        """Every message queued so far, taken as usual."""
        while self._waiter.take_all():
            pass

    def forget(self) -> None:
        """Drops what the lost world left queued, and its partial observations and clocks."""
        self._discarding = True
        try:
            self.take_queued()
        finally:
            self._discarding = False
        self.pairing.clear()


def _robot_pose(msg: Odometry) -> tuple[float, float, float]:
    return pose_to_xy_yaw(msg.pose.pose)


def _victim_xy(msg: PoseStamped) -> tuple[float, float]:
    x, y, _ = pose_to_xy_yaw(msg.pose)
    return x, y

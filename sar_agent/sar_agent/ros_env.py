"""``RosEnv``: the rescue task over the simulator's (or a real e-puck's) ROS 2 topics.

Same Gymnasium API as ``DirectEnv``. Its observation topics are taken by the calling (training)
thread itself through a ``SubscriptionWaiter`` (no executor turn and no thread hand-off per
message: see ``sar_msgs_py.waiting``); its service clients and the arena markers need the node
to be spun by someone else, in a background thread.
"""

from __future__ import annotations

import math
import os
import re
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from sar_agent.envs import (
    ARENA_SETTINGS,
    ArenaSequence,
    SimulatorLost,
    arena_settings,
    observation_space,
    task_for_episode,
)
from sar_agent.task import ACTIONS, EpisodeTracker, TaskConfig
from sar_msgs_py import epuck, names, qos
from sar_msgs_py.conversions import (
    MessageError,
    compressed_image_to_input,
    image_to_input,
    pose_to_xy_yaw,
    time_to_nanoseconds,
    twist_stamped,
    wheel_speeds_to_twist,
)
from sar_msgs_py.epuck import STOPPED, WheelSpeeds
from sar_msgs_py.images import central_crop
from sar_msgs_py.names import LOCKSTEP, REALTIME
from sar_msgs_py.waiting import SubscriptionWaiter, WaiterOnlyGroup

SERVICE_RESET_MODE, MANUAL_RESET_MODE = "service", "manual"
# Command conventions: epuck_ros2 and sim_node take Twist; webots_ros2_epuck on Jazzy (its
# diff_drive_controller) TwistStamped; a Webots-controller-style driver [left, right] rad/s.
TWIST, TWIST_STAMPED, WHEELS = "twist", "twist_stamped", "wheels"
COMMAND_TYPES = {TWIST: Twist, TWIST_STAMPED: TwistStamped, WHEELS: Float64MultiArray}
RAW, COMPRESSED = "raw", "compressed"  # image_transport: image_topic, or image_topic + "/compressed"
# How an observation is assembled. exact: the image, odom and victim pose of one stamp (lockstep,
# where the simulator stamps all three with its step). latest: each image with the newest poses
# (a real robot, whose camera, driver and motion capture stamp on their own clocks).
EXACT, LATEST = "exact", "latest"
SERVICE_RETRY_SEC = 2.0  # wall s without an answer before a service request is sent again
# A topic's stamps going back by more than this: its publisher restarted (a new simulator's clock
# starts at 0), and the episode under way is lost.
CLOCK_JUMP_BACK_SEC = 0.5
# Called with every message the env receives or sends, for a recorder: (topic, message, stamp_ns).
MessageTap = Callable[[str, Any, int], None]


class GraphConflict(RuntimeError):
    """Another graph's nodes on this ROS domain (a second camera, odometry or command source)."""


def publish(publisher: Any, msg: Any, context: Any) -> None:
    """``publisher.publish(msg)``; failing on a shut-down context (Ctrl-C under rclpy.init's default
    signal handlers, which agent_node does not use) is a shutdown
    (``ExternalShutdownException``), not an ``RCLError`` failure of the node."""
    try:
        publisher.publish(msg)
    except Exception:
        if not context.ok():
            raise ExternalShutdownException() from None
        raise


@dataclass(frozen=True)
class RosEnvConfig:
    image_width: int = 52  # the network's input; frames of any size are cropped to its aspect and resized
    image_height: int = 39
    mode: str = LOCKSTEP  # lockstep: one observation per command; realtime: hold for control_period
    control_period: float = 0.5  # s of sim time per action in realtime mode
    image_topic: str = names.TOPIC_IMAGE
    image_transport: str = RAW  # raw: sensor_msgs/Image; compressed: CompressedImage on image_topic/compressed
    camera_info_topic: str = names.TOPIC_CAMERA_INFO  # read once, to warn about a camera unlike the trained one
    odom_topic: str = names.TOPIC_ODOM
    victim_topic: str = names.TOPIC_VICTIM_POSE
    command_topic: str = names.TOPIC_CMD_VEL
    command_type: str = ""  # twist | twist_stamped | wheels; '' = wheels on a wheel_velocities topic, else twist
    command_frame_id: str = names.FRAME_BASE  # header.frame_id of twist_stamped commands
    # The driver's geometry, which turns a Twist back into wheel speeds: epuck_ros2's wheel_distance
    # is 0.05685 m, the simulator's axle 0.052 m. With the driver's numbers, the robot's wheels turn
    # at exactly the speeds of the action table.
    wheel_radius: float = epuck.WHEEL_RADIUS
    wheel_separation: float = epuck.AXLE_LENGTH
    trained_horizontal_fov: float = epuck.CAMERA_HORIZONTAL_FOV  # rad, the camera the policy was trained with
    sync: str = ""  # exact | latest; '' = exact in lockstep, latest in realtime
    pose_max_age: float = 0.5  # s: latest sync takes no robot pose further than this from the image's stamp
    observation_timeout: float = 5.0  # s of wall time before a step is given up
    # s of wall time a wait polls (no blocking) before it blocks: a lockstep step is ~4 ms, and a
    # thread that blocks that long wakes on a cold vCPU (see sar_msgs_py.waiting); 0 = block.
    observation_poll_period: float = 0.01
    service_timeout: float = 30.0  # s of wall time for the simulator's reset/parameter services
    # s of wall time a second camera, odometry or command publisher may stay before the run stops:
    # a node killed without a goodbye stays on the DDS graph until its lease runs out (Fast DDS: 20 s).
    stale_endpoint_grace: float = 30.0
    sim_node: str = names.SIM_NODE_NAME  # whose seed/arena_index parameters pick the arena
    # service: sim_node builds the episode's arena (reset service, seed/arena_index parameters).
    # manual: a real robot; reset stops it and waits until someone repositions it and calls the
    # agent's ~/episode_ready service (std_srvs/Trigger), then takes the next observation.
    reset_mode: str = SERVICE_RESET_MODE

    def __post_init__(self) -> None:
        def one_of(name: str, value: str, allowed: tuple[str, ...]) -> None:
            if value not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(repr(a) for a in allowed)}, got '{value}'")
        one_of("mode", self.mode, (LOCKSTEP, REALTIME))
        one_of("command_type", self.command_type, ("", *COMMAND_TYPES))
        one_of("image_transport", self.image_transport, (RAW, COMPRESSED))
        one_of("sync", self.sync, ("", EXACT, LATEST))
        one_of("reset_mode", self.reset_mode, (SERVICE_RESET_MODE, MANUAL_RESET_MODE))
        for name in ("image_topic", "camera_info_topic", "odom_topic", "victim_topic", "command_topic"):
            if not getattr(self, name):
                raise ValueError(f"{name} must not be empty")
        if self.observation_timeout <= 0 or self.service_timeout <= 0 or self.control_period <= 0:
            raise ValueError("timeouts and control_period must be positive")
        if not self.stale_endpoint_grace >= 0:
            raise ValueError(f"stale_endpoint_grace must be >= 0 s, got {self.stale_endpoint_grace}")
        if not 0.0 <= self.observation_poll_period <= 1.0:
            raise ValueError(f"observation_poll_period must be in [0, 1] s, got {self.observation_poll_period}")
        if not (self.wheel_radius > 0 and self.wheel_separation > 0 and self.pose_max_age > 0):
            raise ValueError("wheel_radius, wheel_separation and pose_max_age must be positive")

    @property
    def resolved_command_type(self) -> str:
        if self.command_type:
            return self.command_type
        return WHEELS if self.command_topic.rstrip("/").endswith(names.TOPIC_WHEEL_VELOCITIES) else TWIST

    @property
    def resolved_sync(self) -> str:
        return self.sync or (EXACT if self.mode == LOCKSTEP else LATEST)

    @property
    def subscribed_image_topic(self) -> str:
        return self.image_topic if self.image_transport == RAW else f"{self.image_topic}/compressed"


def recorded_topics(config: RosEnvConfig) -> dict[str, tuple[str, str, QoSProfile]]:
    """What a recorder gets from ``RosEnv``'s tap: role -> (topic as subscribed or published, type
    name as rosbag2 writes it, offered QoS). The roles are sar's own topic names."""
    image_type = "sensor_msgs/msg/Image" if config.image_transport == RAW else "sensor_msgs/msg/CompressedImage"
    command_type = {TWIST: "geometry_msgs/msg/Twist", TWIST_STAMPED: "geometry_msgs/msg/TwistStamped",
                    WHEELS: "std_msgs/msg/Float64MultiArray"}[config.resolved_command_type]
    return {
        names.TOPIC_IMAGE: (config.subscribed_image_topic, image_type, qos.SENSOR_QOS),
        names.TOPIC_ODOM: (config.odom_topic, names.TYPE_NAMES[names.TOPIC_ODOM], qos.SENSOR_QOS),
        names.TOPIC_VICTIM_POSE: (config.victim_topic, names.TYPE_NAMES[names.TOPIC_VICTIM_POSE], qos.SENSOR_QOS),
        names.TOPIC_ARENA_MARKERS: (names.TOPIC_ARENA_MARKERS, names.TYPE_NAMES[names.TOPIC_ARENA_MARKERS],
                                    qos.LATCHED_QOS),
        names.TOPIC_CMD_VEL: (config.command_topic, command_type, qos.COMMAND_QOS),
    }


@dataclass(frozen=True)
class CameraCheck:
    """The robot's camera (from camera_info) against the one the policy was trained with."""

    width: int
    height: int
    horizontal_fov: float  # rad, of the whole frame
    cropped_fov: float  # rad, of the part kept after the central crop to the trained aspect
    trained_aspect: float
    trained_fov: float

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def warnings(self) -> list[str]:
        lines = []
        if abs(self.aspect - self.trained_aspect) > 0.01 * self.trained_aspect:
            lines.append(f"camera is {self.width}x{self.height} (aspect {self.aspect:.3f}), the policy was trained "
                         f"at aspect {self.trained_aspect:.3f}: every frame is cropped centrally to "
                         f"{self.trained_aspect:.3f} before it is resized")
        if abs(self.cropped_fov - self.trained_fov) > 0.05 * self.trained_fov:
            lines.append(f"camera horizontal field of view is {self.cropped_fov:.3f} rad after the crop "
                         f"({math.degrees(self.cropped_fov):.1f} deg), the policy was trained with "
                         f"{self.trained_fov:.3f} rad ({math.degrees(self.trained_fov):.1f} deg): objects look "
                         f"{self.trained_fov / self.cropped_fov:.2f}x their trained size")
        return lines


def check_camera(msg: CameraInfo, config: RosEnvConfig) -> CameraCheck | None:
    """None when camera_info carries no usable intrinsics (fx <= 0 or no size)."""
    width, height, fx = int(msg.width), int(msg.height), float(msg.k[0]) if len(msg.k) else 0.0
    if width <= 0 or height <= 0 or not fx > 0:
        return None
    trained_aspect = config.image_width / config.image_height
    kept_width = central_crop(np.empty((height, width, 0), np.uint8), trained_aspect).shape[1]
    return CameraCheck(width, height, 2.0 * math.atan(width / (2.0 * fx)), 2.0 * math.atan(kept_width / (2.0 * fx)),
                       trained_aspect, config.trained_horizontal_fov)


@dataclass
class _Observation:
    stamp_ns: int
    image: np.ndarray | None = None
    robot_pose: tuple[float, float, float] | None = None
    victim_xy: tuple[float, float] | None = None

    def complete(self) -> bool:
        return self.image is not None and self.robot_pose is not None and self.victim_xy is not None


class RosEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, node: Node, config: RosEnvConfig | None = None, task_config: TaskConfig | None = None,
                 tap: MessageTap | None = None, robot_name: str = "") -> None:
        self.node = node
        self.robot_name = robot_name or node.get_namespace()  # for logs: which robot (its namespace)
        self.config = config or RosEnvConfig()
        self.task_config = task_config or TaskConfig()
        self.observation_space = observation_space(self.config.image_height, self.config.image_width)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.counters: Counter[str] = Counter()
        self.camera: CameraCheck | None = None  # from the first camera_info, if the robot sends one
        self._tap = tap
        self._sync = self.config.resolved_sync
        self._command_type = self.config.resolved_command_type
        self._arenas = ArenaSequence()
        self._partial: dict[int, _Observation] = {}
        self._latest: _Observation | None = None
        self._latest_pose: tuple[int, tuple[float, float, float]] | None = None  # latest sync: (stamp, pose)
        self._latest_victim: tuple[float, float] | None = None
        self._newest_stamp_ns = -1  # of any observation message: where a manual reset starts after
        self._newest_by_topic: dict[str, int] = {}  # to notice a publisher whose clock restarted
        self._clock_jump: str = ""  # what noticed it, until reconnect()
        self._discarding = False  # reconnect() drains what the lost world left queued
        self._tracker: EpisodeTracker | None = None
        self._awaited_after_ns = -1
        self._awaited_from_ns = 0
        self._arena = (0, 0)
        self._settings_sent = ("", "", "")  # the simulator's layout, randomization and shift as last set (its defaults)
        self._waiting_for_ready = False
        self.stamp_ns = 0  # sim time of the latest observation returned (not in info: see DirectEnv)
        self._create_interfaces()

    # --- interfaces ------------------------------------------------------------------------
    def _create_interfaces(self) -> None:
        node, cfg = self.node, self.config
        group = WaiterOnlyGroup()  # taken in the calling thread by self._waiter, never by an executor
        image_type, on_image = ((Image, self._on_image) if cfg.image_transport == RAW
                                else (CompressedImage, self._on_compressed_image))
        # Poses first: one take_all then pairs an image with poses at least as new (latest sync).
        observation_subscriptions = [
            node.create_subscription(Odometry, cfg.odom_topic, self._on_odom, qos.SENSOR_QOS, callback_group=group),
            node.create_subscription(PoseStamped, cfg.victim_topic, self._on_victim, qos.SENSOR_QOS,
                                     callback_group=group),
            node.create_subscription(image_type, cfg.subscribed_image_topic, on_image, qos.SENSOR_QOS,
                                     callback_group=group)]
        self._waiter = SubscriptionWaiter(node.context, observation_subscriptions)
        node.create_subscription(MarkerArray, names.TOPIC_ARENA_MARKERS, self._on_markers, qos.LATCHED_QOS)
        self._camera_info_sub = node.create_subscription(CameraInfo, cfg.camera_info_topic, self._on_camera_info,
                                                         qos.SENSOR_QOS)
        self._command_pub = node.create_publisher(COMMAND_TYPES[self._command_type], cfg.command_topic,
                                                  qos.COMMAND_QOS)
        self._reset_client = node.create_client(Trigger, names.SERVICE_RESET)
        self._parameter_client = node.create_client(SetParameters, f"{cfg.sim_node}/set_parameters")
        self._episode_ready = threading.Event()
        if cfg.reset_mode == MANUAL_RESET_MODE:  # served by the node's background executor
            self._ready_service = node.create_service(Trigger, names.SERVICE_EPISODE_READY, self._on_episode_ready)

    def _on_episode_ready(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self._waiting_for_ready
        response.message = "episode starts" if response.success else "not waiting for a reset: ignored"
        if response.success:
            self._episode_ready.set()
        return response

    def _reject(self, role: str, error: Exception) -> None:
        self.counters[f"rejected_{role}"] += 1
        self.node.get_logger().warn(f"dropped {role} ({self.counters[f'rejected_{role}']} so far): {error}",
                                    throttle_duration_sec=2.0)

    def _store(self, stamp_ns: int, **fields: Any) -> None:
        """exact sync: an observation is complete once all three topics of its stamp are in."""
        observation = self._partial.setdefault(stamp_ns, _Observation(stamp_ns))
        for name, value in fields.items():
            setattr(observation, name, value)
        if observation.complete() and (self._latest is None or stamp_ns > self._latest.stamp_ns):
            self._latest = observation
            # Older partial sets can never complete usefully any more.
            self._partial = {s: o for s, o in self._partial.items() if s > stamp_ns}
        elif len(self._partial) > 64:  # a topic went silent: do not grow without bound
            self._partial.pop(min(self._partial))

    def _seen(self, topic: str, stamp_ns: int) -> bool:
        """Notes a message's stamp; False (and the world counts as lost) if its topic's clock went back."""
        newest = self._newest_by_topic.get(topic, -1)
        if newest - stamp_ns > CLOCK_JUMP_BACK_SEC * 1e9:
            self.counters["clock_jumps"] += 1
            self._clock_jump = (f"the clock of {topic} jumped back from {newest / 1e9:.3f} s to "
                                f"{stamp_ns / 1e9:.3f} s: the simulator restarted")
            return False
        self._newest_by_topic[topic] = max(newest, stamp_ns)
        self._newest_stamp_ns = max(self._newest_stamp_ns, stamp_ns)
        return True

    def _on_image(self, msg: Image) -> None:
        self._accept_frame(msg, image_to_input)

    def _on_compressed_image(self, msg: CompressedImage) -> None:
        self._accept_frame(msg, compressed_image_to_input)

    def _accept_frame(self, msg: Any, to_input: Callable[[Any, int, int], np.ndarray]) -> None:
        """Any size and encoding: decoded, cropped to the policy's aspect and area-resized
        (sar_msgs_py.images.fit, the simulator's own downsampling)."""
        if self._discarding:
            return
        try:
            image = to_input(msg, self.config.image_height, self.config.image_width)
        except MessageError as error:
            return self._reject(names.TOPIC_IMAGE, error)
        stamp = time_to_nanoseconds(msg.header.stamp)
        if not self._seen(names.TOPIC_IMAGE, stamp):
            return
        self.counters["frames"] += 1
        self._emit(names.TOPIC_IMAGE, msg, stamp)
        if self._sync == EXACT:
            return self._store(stamp, image=image)
        if self._latest_pose is None or self._latest_victim is None:
            self.counters["frames_without_pose"] += 1
            return
        pose_stamp, pose = self._latest_pose
        if abs(stamp - pose_stamp) > self.config.pose_max_age * 1e9:
            self.counters["frames_with_stale_pose"] += 1
            self.node.get_logger().warn(
                f"frame at {stamp / 1e9:.3f} s dropped: the newest {self.config.odom_topic} is "
                f"{(stamp - pose_stamp) / 1e9:+.3f} s away (pose_max_age {self.config.pose_max_age} s); "
                "are the camera, odometry and motion capture on one clock?", throttle_duration_sec=5.0)
            return
        if self._latest is None or stamp > self._latest.stamp_ns:
            self._latest = _Observation(stamp, image, pose, self._latest_victim)

    def _on_odom(self, msg: Odometry) -> None:
        if self._discarding:
            return
        try:
            pose = pose_to_xy_yaw(msg.pose.pose)
        except MessageError as error:
            return self._reject(names.TOPIC_ODOM, error)
        stamp = time_to_nanoseconds(msg.header.stamp)
        if not self._seen(names.TOPIC_ODOM, stamp):
            return
        self._emit(names.TOPIC_ODOM, msg, stamp)
        if self._sync == EXACT:
            self._store(stamp, robot_pose=pose)
        else:
            self._latest_pose = (stamp, pose)

    def _on_victim(self, msg: PoseStamped) -> None:
        if self._discarding:
            return
        try:
            x, y, _ = pose_to_xy_yaw(msg.pose)
        except MessageError as error:
            return self._reject(names.TOPIC_VICTIM_POSE, error)
        stamp = time_to_nanoseconds(msg.header.stamp)
        self._emit(names.TOPIC_VICTIM_POSE, msg, stamp)
        if self._sync == EXACT:
            self._store(stamp, victim_xy=(x, y))
        else:  # a victim does not move: its newest pose holds, however old (a latched or slow publisher)
            self._latest_victim = (x, y)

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

    def _emit(self, topic: str, msg: Any, stamp_ns: int) -> None:
        if self._tap is not None:
            self._tap(topic, msg, stamp_ns)

    # --- waiting ---------------------------------------------------------------------------
    def _check_running(self) -> None:
        """A shut-down context (Ctrl-C under rclpy's handlers) ends the episode at once, not as a timeout."""
        if not self.node.context.ok():
            raise ExternalShutdownException()

    def _wait_for(self, predicate: Callable[[_Observation], bool], timeout: float) -> _Observation | None:
        start = time.monotonic()
        deadline, poll_end = start + timeout, start + self.config.observation_poll_period
        while True:
            self._check_running()
            if self._clock_jump:
                raise SimulatorLost(self._clock_jump)
            if self._latest is not None and predicate(self._latest):
                return self._latest
            now = time.monotonic()
            remaining = deadline - now
            if remaining <= 0:
                return None
            try:
                self._waiter.spin_once(min(remaining, 0.1), max(0.0, poll_end - now))
            except Exception:  # the rcl wait fails once the context is shut down (Ctrl-C): not a failure
                self._check_running()
                raise

    def _call(self, client: Any, request: Any, what: str) -> Any:
        """One service call, sent again every ``SERVICE_RETRY_SEC`` without an answer.

        Why: the server may see our request before it has matched our response reader (discovery
        matches each endpoint on its own, and slowly on a busy machine); its answer is then lost
        for good. Both calls the env makes (the arena's parameters, reset) may run twice: the
        second reset rebuilds the same arena from scratch.
        """
        if not client.wait_for_service(timeout_sec=self.config.service_timeout):
            self._check_running()
            raise SimulatorLost(f"{what}: service {client.srv_name} not available after "
                                f"{self.config.service_timeout} s (is sim_node running?)")
        done = threading.Event()  # set by whichever request is answered first
        deadline = time.monotonic() + self.config.service_timeout
        sent: list[Any] = []
        while True:
            sent.append(client.call_async(request))
            sent[-1].add_done_callback(lambda _f: done.set())
            resend_at = min(deadline, time.monotonic() + SERVICE_RETRY_SEC)
            while not done.wait(min(0.1, max(0.0, resend_at - time.monotonic()))):
                self._check_running()
                if time.monotonic() >= deadline:
                    raise SimulatorLost(f"{what}: no answer from {client.srv_name} in "
                                        f"{self.config.service_timeout} s")
                if time.monotonic() >= resend_at:
                    break
            if done.is_set():
                return next(f for f in sent if f.done()).result()
            self.counters["service_retries"] += 1
            self.node.get_logger().warn(f"{what}: no answer from {client.srv_name} in {SERVICE_RETRY_SEC} s, "
                                        "asking again", throttle_duration_sec=5.0)

    def _select_arena(self, arena_seed: int, arena_index: int, settings: tuple[str, str, str]) -> None:
        """The simulator's seed and arena_index, and its layout, randomization and shift when they
        change (a simulator that only builds the paper's arenas need not know those three)."""
        def integer(name: str, value: int) -> ParameterMsg:
            return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                                integer_value=value))

        def string(name: str, value: str) -> ParameterMsg:
            return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                                string_value=value))
        parameters = [integer("seed", arena_seed), integer("arena_index", arena_index)]
        parameters += [string(name, value) for name, value, sent in zip(ARENA_SETTINGS, settings,
                                                                         self._settings_sent) if value != sent]
        response = self._call(self._parameter_client, SetParameters.Request(parameters=parameters),
                              "choosing the arena")
        failures = [r.reason for r in response.results if not r.successful]
        if failures:
            raise RuntimeError(f"simulator refused the arena parameters: {failures}")
        self._settings_sent = settings

    # --- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._arena = self._arenas.choose(seed, options)
        self._check_alone()
        if self.config.reset_mode == MANUAL_RESET_MODE:
            first_stamp = self._wait_for_manual_reset()
        else:
            first_stamp = self._reset_simulator(arena_settings(options))
        observation = self._wait_for(lambda o: o.stamp_ns >= first_stamp, self.config.observation_timeout)
        if observation is None:
            raise SimulatorLost(f"no observation after reset within {self.config.observation_timeout} s")
        self._tracker = EpisodeTracker(task_for_episode(self.task_config, options), observation.robot_pose[:2],
                                       observation.victim_xy)
        self._wait_for_command_subscriber()
        self._awaited_after_ns = self.stamp_ns = observation.stamp_ns
        return observation.image, self._info(observation)

    def _check_alone(self) -> None:
        """One camera and one odometry source on the graph, or the episode would mix two worlds.

        Two sar graphs on one ROS domain hear each other: each simulator takes both agents'
        commands and answers both agents' resets, and each agent takes both simulators' frames.
        Fail with the remedy instead of training on that.
        """
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        for topic in (self.config.subscribed_image_topic, self.config.odom_topic):
            self._wait_until_alone(self.node.resolve_topic_name(topic), lambda name, count: (
                f"{count} publishers on {name}: another simulator or robot runs on this ROS domain "
                f"(ROS_DOMAIN_ID={domain}); give each graph a domain of its own (export ROS_DOMAIN_ID=<n> "
                "before starting it) or a namespace"))

    def _check_sole_commander(self) -> None:
        """Lockstep: nobody but us publishes commands, or the simulator steps for none (every
        command steps its world): stop the run with the remedy, the last checkpoint standing."""
        if self._command_pub.get_subscription_count():
            self._wait_until_alone(self._command_pub.topic_name, lambda name, count: (
                f"{count} publishers on {name}: another node sends commands on this ROS domain, and in "
                "lockstep each would step the world; stop it (or give each graph a ROS_DOMAIN_ID of its own) "
                "and start the run again: it resumes"))

    def _wait_until_alone(self, name: str, problem: Callable[[str, int], str]) -> None:
        """Until one publisher is left on ``name``; GraphConflict(problem) after stale_endpoint_grace.

        Why wait: a node that was killed (a simulator restarted under a supervisor) stays on the
        graph until its DDS lease runs out, though it publishes nothing any more.
        """
        deadline = None
        while (count := self.node.count_publishers(name)) > 1:
            now = time.monotonic()
            if deadline is None:
                deadline = now + self.config.stale_endpoint_grace
                self.node.get_logger().warn(f"{count} publishers on {name}: waiting up to "
                                            f"{self.config.stale_endpoint_grace:.0f} s in case one belongs to a node "
                                            "that died (it stays on the graph until its DDS lease runs out)")
            if now >= deadline:
                raise GraphConflict(problem(name, count))
            self._check_running()
            time.sleep(0.1)

    def available(self) -> bool:
        """Whether the simulator seems to be there (its reset service and camera on the graph): a
        quick look, no waiting, before a lost robot is tried again."""
        self._check_running()
        if self.config.reset_mode == SERVICE_RESET_MODE and not self._reset_client.service_is_ready():
            return False
        return self.node.count_publishers(self.node.resolve_topic_name(self.config.subscribed_image_topic)) > 0

    def reconnect(self) -> None:
        """Forget the lost world: what it left queued, its clock, the appearance it was set to.
        The next ``reset`` then starts on whatever simulator answers now."""
        self._discarding = True
        try:
            while self._waiter.take_all():
                pass
        finally:
            self._discarding = False
        self._partial, self._latest = {}, None
        self._latest_pose, self._latest_victim = None, None
        self._newest_stamp_ns, self._newest_by_topic, self._clock_jump = -1, {}, ""
        self._settings_sent = ("", "", "")  # a new simulator starts with its defaults
        self._tracker = None
        self.counters["reconnects"] += 1

    def _reset_simulator(self, settings: tuple[str, str, str]) -> int:
        """Builds the chosen arena in sim_node; returns the stamp of its first observation."""
        self._select_arena(*self._arena, settings)
        response = self._call(self._reset_client, Trigger.Request(), "reset")
        if not response.success:
            raise RuntimeError(f"simulator reset failed: {response.message}")
        match = re.search(r"stamp_ns=(\d+)", response.message)
        return int(match.group(1)) if match else 0

    def _wait_for_manual_reset(self) -> int:
        """Stops the robot and waits for ~/episode_ready; returns the stamp the episode starts after
        (observations older than the call show the robot before it was put in place)."""
        self._publish_command(STOPPED, self._latest_stamp_ns)
        self._episode_ready.clear()
        self._waiting_for_ready = True
        service = self.node.resolve_service_name(names.SERVICE_EPISODE_READY, only_expand=True)
        logger, reminder_at = self.node.get_logger(), 0.0
        try:
            while not self._episode_ready.wait(0.1):
                self._check_running()
                if time.monotonic() >= reminder_at:
                    logger.info(f"reset: put the robot in place, then call {service} (std_srvs/srv/Trigger)")
                    reminder_at = time.monotonic() + 30.0
        finally:
            self._waiting_for_ready = False
        # What queued up while the robot was carried shows it before it was in place: take it all,
        # and start after the newest stamp seen so far.
        while self._waiter.take_all():
            pass
        return self._newest_stamp_ns + 1

    def _wait_for_command_subscriber(self) -> None:
        """Until the simulator's (or robot's) command subscription is matched: reliable QoS only
        delivers to matched readers, so an earlier command would be lost and lockstep would sit out
        a whole observation timeout. Discovery matches each endpoint on its own, so seeing the
        simulator's observations does not imply that it already sees our publisher."""
        deadline = time.monotonic() + self.config.service_timeout
        while self._command_pub.get_subscription_count() == 0:
            self._check_running()
            if time.monotonic() >= deadline:
                raise SimulatorLost(f"nothing subscribes to {self._command_pub.topic_name} after "
                                    f"{self.config.service_timeout} s (is sim_node running?)")
            time.sleep(0.005)

    def step_async(self, action: int) -> None:
        if self._tracker is None:
            raise RuntimeError("reset() must be called before step()")
        self._check_running()  # Ctrl-C: a shutdown, before a graph query fails on the dead context
        if self.config.mode == LOCKSTEP:
            self._check_sole_commander()
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        latest = self._latest_stamp_ns
        self._awaited_from_ns = latest + int(round(self.config.control_period * 1e9))
        self._publish_command(ACTIONS[int(action)].wheels, latest)

    @property
    def _latest_stamp_ns(self) -> int:
        return self._latest.stamp_ns if self._latest is not None else 0

    def _publish_command(self, wheels: WheelSpeeds, stamp_ns: int) -> None:
        """Sends one command; the recorder files it under ``stamp_ns``, the observation it answers."""
        cfg = self.config
        if self._command_type == WHEELS:
            command: Any = Float64MultiArray(data=[wheels.left, wheels.right])
        else:
            command = wheel_speeds_to_twist(wheels, wheel_radius=cfg.wheel_radius, axle_length=cfg.wheel_separation)
            if self._command_type == TWIST_STAMPED:  # stamped now, on the node's clock (sim time under use_sim_time)
                command = twist_stamped(command, self.node.get_clock().now().to_msg(), cfg.command_frame_id)
        publish(self._command_pub, command, self.node.context)
        self.counters["commands"] += 1
        self._emit(names.TOPIC_CMD_VEL, command, stamp_ns)

    def step_wait(self) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._tracker is None:
            raise RuntimeError("step_wait() without step_async()")
        if self.config.mode == LOCKSTEP:
            after = self._awaited_after_ns
            observation = self._wait_for(lambda o: o.stamp_ns > after, self.config.observation_timeout)
        else:
            start = self._awaited_from_ns
            observation = self._wait_for(lambda o: o.stamp_ns >= start, self.config.observation_timeout)
        if observation is None:
            self.counters["observation_timeouts"] += 1
            raise SimulatorLost(f"no observation within {self.config.observation_timeout} s of a command")
        self._awaited_after_ns = self.stamp_ns = observation.stamp_ns
        outcome = self._tracker.update(observation.robot_pose[:2], observation.victim_xy)
        return observation.image, outcome.reward, outcome.success, outcome.truncated, self._info(observation)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.step_async(action)
        return self.step_wait()

    def _info(self, observation: _Observation) -> dict[str, Any]:
        tracker = self._tracker
        distance = tracker.distance if tracker else math.dist(observation.robot_pose[:2], observation.victim_xy)
        return {"distance": distance, "success": bool(tracker.success) if tracker else False,
                "arena_seed": self._arena[0], "arena_index": self._arena[1], "pose": observation.robot_pose,
                "victim": observation.victim_xy}

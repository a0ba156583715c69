"""``RosEnvConfig``: which topics, message types and timeouts ``RosEnv`` uses, checked once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray

from sar_agent.ros.pairing import EXACT, LATEST
from sar_msgs_py import epuck, names, qos
from sar_msgs_py.names import LOCKSTEP, REALTIME

SERVICE_RESET_MODE, MANUAL_RESET_MODE = "service", "manual"
# Command conventions: epuck_ros2 and sim_node take Twist; webots_ros2_epuck on Jazzy (its
# diff_drive_controller) TwistStamped; a Webots-controller-style driver [left, right] rad/s.
TWIST, TWIST_STAMPED, WHEELS = "twist", "twist_stamped", "wheels"
COMMAND_TYPES = {TWIST: Twist, TWIST_STAMPED: TwistStamped, WHEELS: Float64MultiArray}
RAW, COMPRESSED = "raw", "compressed"  # image_transport: image_topic, or image_topic + "/compressed"
# Called with every message the env receives or sends, for a recorder: (topic, message, stamp_ns).
MessageTap = Callable[[str, Any, int], None]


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

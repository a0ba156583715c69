"""Stand-ins for the robots a user has, as real rclpy nodes: the e-puck2 with epuck_ros2, and the
Webots e-puck with webots_ros2_epuck on Jazzy. Each publishes what its driver publishes (topics,
types, encodings, rates, stamps) and remembers every command it receives, for the tests to check.

Numbers from cyberbotics/epuck_ros2 (driver.cpp: wheel_distance 0.05685 m, radius 0.02 m, wheel
speeds clipped to 1108 * 0.0068 rad/s, odom on a 64 ms timer from the steppers' counts;
camera.cpp: image_raw 640x480 rgb8 at 10 Hz, depth 1; camera.yaml: fx 940.8) and
cyberbotics/webots_ros2 (Ros2Camera.cpp: /camera/image_color bgra8, reliable sensor QoS;
ros2_control.yml: wheel_separation 0.052 x 1.095; robot_launch.py: /cmd_vel TwistStamped on Jazzy).
"""

from __future__ import annotations

import io
import math
import threading
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from PIL import Image as PilImage
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from sar_msgs_py.conversions import seconds_to_time, time_to_nanoseconds, yaw_to_quaternion
from sar_msgs_py.epuck import WheelSpeeds, twist_to_wheels

EPUCK2_MAX_WHEEL_SPEED = 1108 * 0.0068  # rad/s, the driver's clip
DEPTH_1 = QoSProfile(depth=1)  # rclcpp's create_publisher(topic, 1): reliable, keep last 1
SENSOR_RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)  # SensorDataQoS().reliable()


@dataclass
class Received:
    """A command as the robot's driver turns it into wheel speeds."""

    message: object
    wheels: WheelSpeeds
    clock_ns: int  # the robot's clock when it arrived


@dataclass
class PlanarPose:
    x: float = 0.7
    y: float = 0.7
    yaw: float = -2.4  # facing the victim's corner

    def integrate(self, wheels: WheelSpeeds, radius: float, separation: float, dt: float) -> None:
        """Where commanded wheel speeds take a robot in free space: what stepper odometry reports,
        whether or not something blocks it."""
        linear = radius * (wheels.left + wheels.right) / 2.0
        angular = radius * (wheels.right - wheels.left) / separation
        self.x += linear * math.cos(self.yaw) * dt
        self.y += linear * math.sin(self.yaw) * dt
        self.yaw = math.remainder(self.yaw + angular * dt, math.tau)


@dataclass
class Camera:
    width: int = 640
    height: int = 480
    fx: float = 940.8  # epuck_ros2_camera/camera_info/camera.yaml
    frames_sent: int = 0
    base: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        # Sky over floor, a red victim-sized patch in the middle: enough to be a plausible frame.
        frame = np.empty((self.height, self.width, 3), np.uint8)
        frame[: self.height // 2] = (235, 235, 240)
        frame[self.height // 2:] = (140, 135, 128)
        frame[self.height // 2 - 40: self.height // 2 + 20, self.width // 2 - 30: self.width // 2 + 30] = (220, 25, 25)
        self.base = frame

    def info(self, stamp: object, frame_id: str) -> CameraInfo:
        msg = CameraInfo(width=self.width, height=self.height, distortion_model="plumb_bob")
        msg.header.stamp, msg.header.frame_id = stamp, frame_id
        msg.k = [self.fx, 0.0, self.width / 2, 0.0, self.fx, self.height / 2, 0.0, 0.0, 1.0]
        return msg


class FakeRobot:
    """What both drivers share: a camera timer, odometry from commanded wheel speeds, a victim
    pose from "motion capture", and a log of received commands."""

    def __init__(self, node: Node, *, radius: float, separation: float, limit: float) -> None:
        self.node, self.radius, self.separation, self.limit = node, radius, separation, limit
        self.pose, self.camera = PlanarPose(), Camera()
        self.received: list[Received] = []
        self.info_subscribers: list[int] = []  # camera_info's subscriber count at each command received
        self.agent_status: dict[str, str] = {}  # the last agent/status values heard
        self.agent_status_level = -1
        self.wheels = WheelSpeeds(0.0, 0.0)
        self._lock = threading.Lock()
        node.create_subscription(DiagnosticArray, "agent/status", self._on_agent_status, 10)
        self.odom_pub = node.create_publisher(Odometry, self.odom_topic, DEPTH_1)
        self.victim_pub = node.create_publisher(PoseStamped, "victim_pose", DEPTH_1)

    odom_topic = "odom"
    encoding, frame_id = "rgb8", "pipuck_image_raw"

    def now_ns(self) -> int:
        """The robot's clock: its stamps, and when a command arrived."""
        return self.node.get_clock().now().nanoseconds

    def stamp(self) -> object:
        return seconds_to_time(self.now_ns() / 1e9)

    def _on_agent_status(self, msg: DiagnosticArray) -> None:
        self.agent_status = {kv.key: kv.value for kv in msg.status[0].values}
        self.agent_status_level = int.from_bytes(msg.status[0].level, "little") if isinstance(
            msg.status[0].level, bytes) else int(msg.status[0].level)

    def take(self, message: object, twist: Twist) -> None:
        speeds = twist_to_wheels(twist.linear.x, twist.angular.z, wheel_radius=self.radius,
                                 axle_length=self.separation)
        clipped = WheelSpeeds(float(np.clip(speeds.left, -self.limit, self.limit)),
                              float(np.clip(speeds.right, -self.limit, self.limit)))
        with self._lock:
            self.received.append(Received(message, speeds, self.now_ns()))
            self.info_subscribers.append(self.info_pub.get_subscription_count())
            self.wheels = clipped

    def publish_odometry(self, dt: float) -> None:
        with self._lock:
            self.pose.integrate(self.wheels, self.radius, self.separation, dt)
            pose = PlanarPose(self.pose.x, self.pose.y, self.pose.yaw)
        stamp = self.stamp()
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, "odom", "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = pose.x, pose.y
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(pose.yaw)
        self.odom_pub.publish(msg)
        victim = PoseStamped()
        victim.header.stamp, victim.header.frame_id = stamp, "odom"
        victim.pose.position.x, victim.pose.position.y, victim.pose.orientation.w = -0.75, -0.75, 1.0
        self.victim_pub.publish(victim)

    def publish_frame(self) -> None:
        """The camera's frame (rgb8 or bgra8) and its camera_info, with one stamp."""
        pixels = np.roll(self.camera.base, self.camera.frames_sent % 7, axis=1)  # a frame that changes
        self.camera.frames_sent += 1
        if self.encoding == "bgra8":
            pixels = np.concatenate((pixels[:, :, ::-1], np.full(pixels.shape[:2] + (1,), 255, np.uint8)), axis=2)
        stamp = self.stamp()
        msg = Image(height=self.camera.height, width=self.camera.width, encoding=self.encoding,
                    step=self.camera.width * pixels.shape[2], data=pixels.tobytes())
        msg.header.stamp, msg.header.frame_id = stamp, self.frame_id
        self.image_pub.publish(msg)
        self.info_pub.publish(self.camera.info(stamp, self.frame_id))
        self.publish_compressed(pixels, stamp)

    def publish_compressed(self, pixels: np.ndarray, stamp: object) -> None:
        pass


class FakeEpuck2(FakeRobot):
    """epuck_ros2 on a real e-puck2: no reset service, no /clock (stamps are the robot's wall clock)."""

    def __init__(self, node: Node) -> None:
        super().__init__(node, radius=0.02, separation=0.05685, limit=EPUCK2_MAX_WHEEL_SPEED)
        self.image_pub = node.create_publisher(Image, "image_raw", DEPTH_1)
        self.compressed_pub = node.create_publisher(CompressedImage, "image_raw/compressed", DEPTH_1)
        self.info_pub = node.create_publisher(CameraInfo, "camera_info", DEPTH_1)
        node.create_subscription(Twist, "cmd_vel", lambda msg: self.take(msg, msg), DEPTH_1)
        node.create_timer(0.064, lambda: self.publish_odometry(0.064))
        node.create_timer(0.1, self.publish_frame)

    def publish_compressed(self, pixels: np.ndarray, stamp: object) -> None:
        """The camera node's JPEG twin of every frame, as sent over Wi-Fi."""
        if self.compressed_pub.get_subscription_count() == 0:
            return
        buffer = io.BytesIO()
        PilImage.fromarray(pixels).save(buffer, format="JPEG", quality=40)
        msg = CompressedImage(format="jpeg", data=buffer.getvalue())
        msg.header.stamp, msg.header.frame_id = stamp, "pipuck_image_compressed"
        self.compressed_pub.publish(msg)


class FakeWebotsEpuck(FakeRobot):
    """webots_ros2_epuck on Jazzy: its own /clock (sim time, here at real time from 1000 s), the
    camera on /camera/image_color in bgra8, TwistStamped on /cmd_vel, /odom from the controller."""

    odom_topic = "/odom"
    encoding, frame_id = "bgra8", "camera"
    START_NS = 1000 * 10**9

    def __init__(self, node: Node) -> None:
        self._started = node.get_clock().now().nanoseconds
        super().__init__(node, radius=0.02, separation=0.052 * 1.095, limit=6.28)
        self.clock_pub = node.create_publisher(Clock, "/clock", 10)
        self.image_pub = node.create_publisher(Image, "/camera/image_color", SENSOR_RELIABLE)
        self.info_pub = node.create_publisher(CameraInfo, "/camera/camera_info", SENSOR_RELIABLE)
        self.camera.fx = 640 / (2 * math.tan(0.84 / 2))  # Webots' E-puck.proto field of view
        node.create_subscription(TwistStamped, "/cmd_vel", lambda msg: self.take(msg, msg.twist), DEPTH_1)
        node.create_timer(0.02, self.publish_clock)  # the controller's 50 Hz
        node.create_timer(0.02, lambda: self.publish_odometry(0.02))
        node.create_timer(0.1, self.publish_frame)

    def now_ns(self) -> int:
        return self.START_NS + self.node.get_clock().now().nanoseconds - self._started

    def publish_clock(self) -> None:
        self.clock_pub.publish(Clock(clock=self.stamp()))


def stamp_ns(msg: TwistStamped) -> int:
    return time_to_nanoseconds(msg.header.stamp)

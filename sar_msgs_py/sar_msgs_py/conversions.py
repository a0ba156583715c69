"""Validated conversions between ROS messages and plain values.

Every function raises ``MessageError`` with a sentence a user can act on; nodes catch it,
log it (throttled), count it and drop or clip the message.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Twist, TwistStamped
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float64MultiArray

from sar_msgs_py.epuck import (
    AXLE_LENGTH,
    MAX_WHEEL_SPEED,
    WHEEL_RADIUS,
    WheelSpeeds,
    clip_wheel_speeds,
    twist_to_wheels,
    wheels_to_twist,
)
from sar_msgs_py.images import RGB8, ImageDecodeError, decode, decode_compressed, decode_fitted, fit


class MessageError(ValueError):
    """A message that cannot be used as it is."""


def image_to_array(msg: Image) -> np.ndarray:
    """``sensor_msgs/Image`` of any size in any encoding of ``sar_msgs_py.images`` to an HxWx3 uint8
    RGB array the caller owns."""
    try:
        return decode(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data)
    except ImageDecodeError as error:
        raise MessageError(str(error)) from None


def image_to_input(msg: Image, height: int, width: int) -> np.ndarray:
    """``sensor_msgs/Image`` straight to the network's height x width x 3 RGB input: exactly
    ``fit(image_to_array(msg), height, width)``, without building the full-size RGB frame."""
    try:
        return decode_fitted(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data, height, width)
    except ImageDecodeError as error:
        raise MessageError(str(error)) from None


def compressed_image_to_input(msg: CompressedImage, height: int, width: int) -> np.ndarray:
    return fit(compressed_image_to_array(msg), height, width)


def compressed_image_to_array(msg: CompressedImage) -> np.ndarray:
    """``sensor_msgs/CompressedImage`` (JPEG or PNG, e.g. ``image_raw/compressed``) to HxWx3 uint8 RGB."""
    if not len(msg.data):
        raise MessageError("compressed image has no data")
    try:
        return decode_compressed(msg.data)
    except ImageDecodeError as error:
        raise MessageError(f"{error} (format '{msg.format}')") from None


def array_to_image(pixels: np.ndarray, stamp: Time, frame_id: str, msg: Image | None = None) -> Image:
    """HxWx3 uint8 array to ``sensor_msgs/Image`` (rgb8, tightly packed); fills ``msg`` if given
    (every field is set, so a publisher may reuse one message per topic)."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 3:
        raise MessageError(f"pixels must be HxWx3 uint8, got {pixels.dtype} {pixels.shape}")
    msg = Image() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = RGB8
    msg.is_bigendian = 0
    msg.step = msg.width * 3
    msg.data = np.ascontiguousarray(pixels).tobytes()
    return msg


def twist_to_wheel_speeds(msg: Twist, limit: float = MAX_WHEEL_SPEED) -> tuple[WheelSpeeds, bool]:
    """``cmd_vel`` to clipped wheel speeds, as the epuck_ros2 driver does; (speeds, clipped)."""
    linear_x, angular_z = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise MessageError(f"cmd_vel has non-finite values (linear.x={linear_x}, angular.z={angular_z})")
    try:  # finite but huge values (e.g. 1e308) overflow to infinite wheel speeds
        return clip_wheel_speeds(twist_to_wheels(linear_x, angular_z), limit)
    except ValueError as error:
        raise MessageError(f"cmd_vel: {error}") from error


def wheel_speeds_to_twist(speeds: WheelSpeeds, *, wheel_radius: float = WHEEL_RADIUS,
                          axle_length: float = AXLE_LENGTH) -> Twist:
    """Wheel speeds to the ``cmd_vel`` that produces them on a driver with this geometry (the
    epuck_ros2 driver's ``wheel_distance`` is 0.05685 m, the simulator's axle 0.052 m)."""
    msg = Twist()
    msg.linear.x, msg.angular.z = wheels_to_twist(speeds, wheel_radius=wheel_radius, axle_length=axle_length)
    return msg


def twist_stamped(twist: Twist, stamp: Time, frame_id: str) -> TwistStamped:
    """``geometry_msgs/TwistStamped`` (diff_drive_controller on Jazzy, webots_ros2_epuck)."""
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.twist = twist
    return msg


def wheel_array_to_speeds(msg: Float64MultiArray, limit: float = MAX_WHEEL_SPEED) -> tuple[WheelSpeeds, bool]:
    """``wheel_velocities`` ([left, right] rad/s) to clipped wheel speeds; (speeds, clipped)."""
    values = list(msg.data)
    if len(values) != 2:
        raise MessageError(f"wheel_velocities needs exactly 2 values [left, right], got {len(values)}")
    try:
        return clip_wheel_speeds(WheelSpeeds(float(values[0]), float(values[1])), limit)
    except ValueError as error:
        raise MessageError(f"wheel_velocities: {error}") from error


def pose_to_xy_yaw(pose: Pose) -> tuple[float, float, float]:
    """Planar (x, y, yaw) of a pose; rejects non-finite values."""
    q = pose.orientation
    values = (pose.position.x, pose.position.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise MessageError("pose has non-finite values")
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return float(pose.position.x), float(pose.position.y), yaw


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def seconds_to_time(seconds: float) -> Time:
    """Sim time in seconds to ``builtin_interfaces/Time`` (exact for multiples of 1 ns)."""
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_to_nanoseconds(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

"""sar_msgs_py.conversions and sar_msgs_py.epuck: validated message <-> value conversions (no ROS graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Twist
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray

from sar_msgs_py import epuck
from sar_msgs_py.conversions import (
    MessageError,
    array_to_image,
    compressed_image_to_array,
    image_to_array,
    pose_to_xy_yaw,
    seconds_to_time,
    time_to_nanoseconds,
    twist_to_wheel_speeds,
    wheel_array_to_speeds,
    wheel_speeds_to_twist,
    yaw_to_quaternion,
)
from sar_msgs_py.epuck import MAX_WHEEL_SPEED, WheelSpeeds, clip_wheel_speeds, twist_to_wheels, wheels_to_twist

STAMP = Time(sec=12, nanosec=500_000_000)


def _pixels(height: int = 39, width: int = 52, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)


def _twist(linear_x: float, angular_z: float) -> Twist:
    msg = Twist()
    msg.linear.x, msg.angular.z = linear_x, angular_z
    return msg


def _wheels(values: list[float]) -> Float64MultiArray:
    return Float64MultiArray(data=values)


# --- images ------------------------------------------------------------------------------------
def test_image_round_trip_is_exact() -> None:
    pixels = _pixels()
    msg = array_to_image(pixels, STAMP, "camera_optical_frame")
    assert (msg.height, msg.width, msg.encoding, msg.step, msg.is_bigendian) == (39, 52, "rgb8", 52 * 3, 0)
    assert msg.header.frame_id == "camera_optical_frame"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    assert len(msg.data) == 39 * 52 * 3
    back = image_to_array(msg)
    assert back.dtype == np.uint8 and back.shape == (39, 52, 3)
    np.testing.assert_array_equal(back, pixels)
    # The result is a copy the caller owns: writing to it changes neither the message nor the source.
    back[0, 0] = 255 - back[0, 0]
    np.testing.assert_array_equal(image_to_array(msg), pixels)


def test_image_pixel_layout_is_row_major_rgb() -> None:
    pixels = np.zeros((2, 3, 3), dtype=np.uint8)
    pixels[0, 1] = (10, 20, 30)  # row 0, column 1
    pixels[1, 2] = (40, 50, 60)
    data = bytes(array_to_image(pixels, STAMP, "f").data)
    assert data[3:6] == bytes((10, 20, 30))
    assert data[(1 * 3 + 2) * 3:(1 * 3 + 2) * 3 + 3] == bytes((40, 50, 60))


def test_array_to_image_rejects_non_rgb_uint8() -> None:
    with pytest.raises(MessageError, match="HxWx3 uint8"):
        array_to_image(np.zeros((4, 4, 3), dtype=np.float32), STAMP, "f")
    with pytest.raises(MessageError, match="HxWx3 uint8"):
        array_to_image(np.zeros((4, 4, 4), dtype=np.uint8), STAMP, "f")
    with pytest.raises(MessageError, match="HxWx3 uint8"):
        array_to_image(np.zeros((4, 4), dtype=np.uint8), STAMP, "f")


def test_image_with_row_padding_is_unpadded() -> None:
    pixels = _pixels(5, 7, seed=3)
    step = 7 * 3 + 11  # e.g. rows aligned by a driver
    padded = np.full((5, step), 0xAB, dtype=np.uint8)
    padded[:, :21] = pixels.reshape(5, 21)
    msg = Image(height=5, width=7, encoding="rgb8", step=step, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_array(msg), pixels)


@pytest.mark.parametrize("encoding", ["bgr8", "rgba8", "bgra8"])
def test_image_in_another_colour_encoding_gives_the_same_pixels(encoding: str) -> None:
    pixels = _pixels(48, 64)  # any size: the agent resizes (sar_msgs_py.images.fit)
    order = pixels[:, :, ::-1] if encoding.startswith("bgr") else pixels
    if encoding.endswith("a8"):
        order = np.concatenate((order, np.zeros((48, 64, 1), np.uint8)), axis=2)
    msg = Image(height=48, width=64, encoding=encoding, step=64 * order.shape[2], data=order.tobytes())
    np.testing.assert_array_equal(image_to_array(msg), pixels)


@pytest.mark.parametrize("encoding", ["16UC1", "bayer_rggb8", ""])
def test_image_rejects_an_unknown_encoding(encoding: str) -> None:
    msg = array_to_image(_pixels(), STAMP, "f")
    msg.encoding = encoding
    with pytest.raises(MessageError, match=f"unsupported image encoding '{encoding}'"):
        image_to_array(msg)


def test_compressed_image_is_decoded_and_an_empty_one_refused() -> None:
    import io

    from PIL import Image as PilImage
    from sensor_msgs.msg import CompressedImage

    pixels = _pixels(12, 16)
    buffer = io.BytesIO()
    PilImage.fromarray(pixels).save(buffer, format="PNG")
    msg = CompressedImage(format="png", data=buffer.getvalue())
    np.testing.assert_array_equal(compressed_image_to_array(msg), pixels)
    with pytest.raises(MessageError, match="no data"):
        compressed_image_to_array(CompressedImage(format="jpeg"))
    with pytest.raises(MessageError, match="cannot be decoded.*format 'jpeg'"):
        compressed_image_to_array(CompressedImage(format="jpeg", data=b"nonsense"))


def test_image_rejects_empty_image() -> None:
    with pytest.raises(MessageError, match="no pixels"):
        image_to_array(Image(height=0, width=5, encoding="rgb8", step=15, data=b""))


def test_image_rejects_short_step() -> None:
    msg = array_to_image(_pixels(), STAMP, "f")
    msg.step = 52 * 3 - 1
    with pytest.raises(MessageError, match="step 155 is shorter than a row of 156 bytes"):
        image_to_array(msg)


@pytest.mark.parametrize("delta", [-1, -156])
def test_image_rejects_short_data(delta: int) -> None:
    msg = array_to_image(_pixels(), STAMP, "f")
    data = bytes(msg.data)
    msg.data = data[:delta]
    with pytest.raises(MessageError, match=f"has {len(data) + delta} bytes, expected step\\*height = {len(data)}"):
        image_to_array(msg)


def test_image_with_trailing_bytes_uses_its_rows() -> None:
    msg = array_to_image(_pixels(), STAMP, "f")
    msg.data = bytes(msg.data) + bytes(3)
    np.testing.assert_array_equal(image_to_array(msg), _pixels())


# --- kinematics --------------------------------------------------------------------------------
@pytest.mark.parametrize("linear_x, angular_z", [(0.1, 0.0), (0.0, 1.5), (0.05, -0.8), (-0.03, 0.4), (0.0, 0.0)])
def test_twist_and_wheels_are_inverse(linear_x: float, angular_z: float) -> None:
    speeds = twist_to_wheels(linear_x, angular_z)
    back = wheels_to_twist(speeds)
    assert back == pytest.approx((linear_x, angular_z), abs=1e-12)


def test_twist_to_wheels_matches_differential_drive() -> None:
    # Forward: both wheels at v / r.
    assert twist_to_wheels(0.1, 0.0) == WheelSpeeds(pytest.approx(5.0), pytest.approx(5.0))
    # Spin left on the spot: left wheel backwards, right forwards, at omega * (L/2) / r.
    spin = twist_to_wheels(0.0, 1.0)
    expected = 1.0 * epuck.AXLE_LENGTH / 2.0 / epuck.WHEEL_RADIUS
    assert spin.left == pytest.approx(-expected) and spin.right == pytest.approx(expected)
    # And back: equal wheels drive straight at r * w; opposite wheels spin at 2 r w / L.
    assert wheels_to_twist(WheelSpeeds(6.28, 6.28)) == pytest.approx((epuck.MAX_LINEAR_SPEED, 0.0))
    assert wheels_to_twist(WheelSpeeds(-2.0, 2.0)) == pytest.approx(
        (0.0, 2.0 * epuck.WHEEL_RADIUS * 2.0 / epuck.AXLE_LENGTH))


def test_wheel_speeds_to_twist_message() -> None:
    msg = wheel_speeds_to_twist(WheelSpeeds(3.0, 6.0))
    assert isinstance(msg, Twist)
    assert (msg.linear.x, msg.angular.z) == pytest.approx(wheels_to_twist(WheelSpeeds(3.0, 6.0)))
    speeds, clipped = twist_to_wheel_speeds(msg)
    assert not clipped
    assert (speeds.left, speeds.right) == pytest.approx((3.0, 6.0))


def test_cmd_vel_within_limit_is_not_clipped() -> None:
    # Just under the top speed (exactly MAX_LINEAR_SPEED / WHEEL_RADIUS rounds to 6.280000000000001).
    speeds, clipped = twist_to_wheel_speeds(_twist(0.999 * epuck.MAX_LINEAR_SPEED, 0.0))
    assert not clipped
    assert (speeds.left, speeds.right) == pytest.approx((0.999 * MAX_WHEEL_SPEED, 0.999 * MAX_WHEEL_SPEED))


@pytest.mark.parametrize("linear_x, angular_z", [(1.0, 0.0), (0.3, 2.0), (-0.5, 1.0), (0.0, 50.0), (1e30, 1e29)])
def test_cmd_vel_clipping_keeps_the_ratio(linear_x: float, angular_z: float) -> None:
    raw = twist_to_wheels(linear_x, angular_z)
    speeds, clipped = twist_to_wheel_speeds(_twist(linear_x, angular_z))
    assert clipped
    assert max(abs(speeds.left), abs(speeds.right)) == pytest.approx(MAX_WHEEL_SPEED)
    # Same direction of travel and the same turn: the wheel ratio (hence the curvature) is kept.
    assert speeds.left * raw.right == pytest.approx(speeds.right * raw.left, rel=1e-9, abs=1e-9)
    assert np.sign(speeds.left) == np.sign(raw.left) and np.sign(speeds.right) == np.sign(raw.right)
    v, w = wheels_to_twist(speeds)
    if linear_x != 0.0 and angular_z != 0.0:
        assert w / v == pytest.approx(angular_z / linear_x, rel=1e-9)


def test_clip_wheel_speeds_custom_limit_and_passthrough() -> None:
    assert clip_wheel_speeds(WheelSpeeds(1.0, -2.0), 3.0) == (WheelSpeeds(1.0, -2.0), False)
    speeds, clipped = clip_wheel_speeds(WheelSpeeds(4.0, -8.0), 2.0)
    assert clipped and speeds == WheelSpeeds(pytest.approx(1.0), pytest.approx(-2.0))
    speeds, clipped = twist_to_wheel_speeds(_twist(0.1, 0.0), limit=1.0)
    assert clipped and (speeds.left, speeds.right) == pytest.approx((1.0, 1.0))


NON_FINITE = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", NON_FINITE)
def test_cmd_vel_rejects_non_finite(bad: float) -> None:
    for msg in (_twist(bad, 0.0), _twist(0.0, bad), _twist(bad, bad)):
        with pytest.raises(MessageError, match="non-finite"):
            twist_to_wheel_speeds(msg)


@pytest.mark.parametrize("linear_x, angular_z", [(1e308, 0.0), (-1e308, 0.0), (1e307, 1.0), (1.7e308, -1.7e308)])
def test_cmd_vel_overflowing_to_infinite_wheel_speeds_is_a_message_error(linear_x: float, angular_z: float) -> None:
    # Finite but so large that v / r overflows: a MessageError (which nodes catch), never a bare ValueError.
    with pytest.raises(MessageError):
        twist_to_wheel_speeds(_twist(linear_x, angular_z))


def test_clip_wheel_speeds_rejects_non_finite() -> None:
    for bad in NON_FINITE:
        with pytest.raises(ValueError, match="non-finite"):
            clip_wheel_speeds(WheelSpeeds(bad, 0.0))
        with pytest.raises(ValueError, match="non-finite"):
            clip_wheel_speeds(WheelSpeeds(1.0, bad))


def test_wheel_array_valid_and_clipped() -> None:
    speeds, clipped = wheel_array_to_speeds(_wheels([1.5, -2.5]))
    assert (speeds, clipped) == (WheelSpeeds(1.5, -2.5), False)
    speeds, clipped = wheel_array_to_speeds(_wheels([12.56, 6.28]))
    assert clipped and (speeds.left, speeds.right) == pytest.approx((6.28, 3.14))
    speeds, clipped = wheel_array_to_speeds(_wheels([1e30, -1e30]))
    assert clipped and (speeds.left, speeds.right) == pytest.approx((6.28, -6.28))


@pytest.mark.parametrize("values", [[], [1.0], [1.0, 2.0, 3.0], [0.0] * 10])
def test_wheel_array_rejects_wrong_length(values: list[float]) -> None:
    with pytest.raises(MessageError, match=f"exactly 2 values \\[left, right\\], got {len(values)}"):
        wheel_array_to_speeds(_wheels(values))


@pytest.mark.parametrize("values", [[math.nan, 1.0], [1.0, math.nan], [math.inf, 0.0], [0.0, -math.inf]])
def test_wheel_array_rejects_non_finite(values: list[float]) -> None:
    with pytest.raises(MessageError, match="wheel_velocities: non-finite"):
        wheel_array_to_speeds(_wheels(values))


# --- poses and time ----------------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, math.pi - 1e-9, -math.pi + 1e-9])
def test_pose_yaw_round_trip(yaw: float) -> None:
    pose = Pose()
    pose.position.x, pose.position.y = 0.25, -0.75
    q = pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(yaw)
    x, y, back = pose_to_xy_yaw(pose)
    assert (x, y) == (0.25, -0.75)
    assert math.remainder(back - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_pose_rejects_non_finite() -> None:
    pose = Pose()
    pose.position.x = math.nan
    with pytest.raises(MessageError, match="non-finite"):
        pose_to_xy_yaw(pose)
    pose = Pose()
    pose.orientation.z = math.inf
    with pytest.raises(MessageError, match="non-finite"):
        pose_to_xy_yaw(pose)


@pytest.mark.parametrize("seconds, sec, nanosec", [(0.0, 0, 0), (0.5, 0, 500_000_000), (12.25, 12, 250_000_000),
                                                    (3600.000000001, 3600, 1)])
def test_seconds_to_time(seconds: float, sec: int, nanosec: int) -> None:
    stamp = seconds_to_time(seconds)
    assert (stamp.sec, stamp.nanosec) == (sec, nanosec)
    assert time_to_nanoseconds(stamp) == sec * 1_000_000_000 + nanosec

"""e-puck constants and differential-drive kinematics (pure Python, no ROS).

Numbers follow the Webots ``E-puck.proto`` (cyberbotics/webots), which the paper's simulation used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WHEEL_RADIUS = 0.02  # m
AXLE_LENGTH = 0.052  # m, distance between the wheel contact points
MAX_WHEEL_SPEED = 6.28  # rad/s, e-puck v1 motor limit
MAX_LINEAR_SPEED = MAX_WHEEL_SPEED * WHEEL_RADIUS  # ~0.126 m/s
BODY_RADIUS = 0.037  # m
BODY_HEIGHT = 0.045  # m
BODY_MASS = 0.15  # kg, total
CAMERA_OFFSET = (0.03, 0.0, 0.028)  # m, from the robot origin (ground level), looking along +x
CAMERA_WIDTH = 52  # px
CAMERA_HEIGHT = 39  # px
CAMERA_HORIZONTAL_FOV = 0.84  # rad
CAMERA_NEAR = 0.0055  # m


@dataclass(frozen=True)
class WheelSpeeds:
    """Left and right wheel angular speeds in rad/s (positive drives the robot forward)."""

    left: float
    right: float


STOPPED = WheelSpeeds(0.0, 0.0)  # the zero command: what a reset and the watchdog send


def twist_to_wheels(linear_x: float, angular_z: float, *, wheel_radius: float = WHEEL_RADIUS,
                    axle_length: float = AXLE_LENGTH) -> WheelSpeeds:
    """Unicycle command (m/s, rad/s) to wheel speeds, as the epuck_ros2 driver computes them."""
    left = (linear_x - angular_z * axle_length / 2.0) / wheel_radius
    right = (linear_x + angular_z * axle_length / 2.0) / wheel_radius
    return WheelSpeeds(left, right)


def wheels_to_twist(speeds: WheelSpeeds, *, wheel_radius: float = WHEEL_RADIUS,
                    axle_length: float = AXLE_LENGTH) -> tuple[float, float]:
    """Wheel speeds to (linear_x m/s, angular_z rad/s)."""
    linear_x = wheel_radius * (speeds.left + speeds.right) / 2.0
    angular_z = wheel_radius * (speeds.right - speeds.left) / axle_length
    return linear_x, angular_z


def clip_wheel_speeds(speeds: WheelSpeeds, limit: float = MAX_WHEEL_SPEED) -> tuple[WheelSpeeds, bool]:
    """Clip each wheel to +-limit, keeping the ratio so a turn stays a turn.

    Returns the clipped speeds and whether clipping happened. Non-finite input raises ValueError:
    there is no sensible wheel speed for NaN.
    """
    if not (math.isfinite(speeds.left) and math.isfinite(speeds.right)):
        raise ValueError(f"non-finite wheel speeds ({speeds.left}, {speeds.right})")
    peak = max(abs(speeds.left), abs(speeds.right))
    if peak <= limit:
        return speeds, False
    scale = limit / peak
    # A full-speed cmd_vel comes back from the twist round trip a few ulps above the limit
    # (6.280000000000001): scale it as any other, but it is not worth a "clipped" warning.
    clipped = peak > limit * (1.0 + 1e-9)
    return WheelSpeeds(speeds.left * scale, speeds.right * scale), clipped

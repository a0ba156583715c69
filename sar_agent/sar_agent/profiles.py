"""Robot profiles: the topic names, message types and control conventions of each robot the agent drives.

A profile is data: one complete, read-only set of ``agent_node`` parameter defaults. It only sets
defaults, so any ``-p name:=value`` still overrides it. Sources: cyberbotics/epuck_ros2 (driver.cpp,
camera.cpp) for the real e-puck2, cyberbotics/webots_ros2 (webots_ros2_epuck's robot_launch.py,
ros2_control.yml, epuck_world.wbt; webots_ros2_driver's Ros2Camera.cpp) for the Webots e-puck.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from sar_msgs_py import epuck, names

PROFILE_KEYS = ("control_mode", "reset_mode", "image_topic", "image_transport", "camera_info_topic", "odom_topic",
                "victim_topic", "command_topic", "command_type", "wheel_radius", "wheel_separation")

ROBOT_PROFILES: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    # sim_node: lockstep (each command steps the world once), a reset service that builds the arena;
    # it takes Twist on cmd_vel and [left, right] on wheel_velocities ('' picks by the topic's name).
    "sar_sim": MappingProxyType({
        "control_mode": "lockstep", "reset_mode": "service",
        "image_topic": names.TOPIC_IMAGE, "image_transport": "raw", "camera_info_topic": names.TOPIC_CAMERA_INFO,
        "odom_topic": names.TOPIC_ODOM, "victim_topic": names.TOPIC_VICTIM_POSE,
        "command_topic": names.TOPIC_CMD_VEL, "command_type": "",
        "wheel_radius": epuck.WHEEL_RADIUS, "wheel_separation": epuck.AXLE_LENGTH,
    }),
    # The real e-puck2 with epuck_ros2: image_raw 640x480 rgb8 at 10 Hz (and image_raw/compressed),
    # odom from the steppers' counts on a 64 ms timer, cmd_vel Twist converted with wheel_distance
    # 0.05685 m; no reset service and no /clock (use_sim_time false). Poses of the robot and the
    # victim must come from motion capture, remapped onto odom and victim_pose.
    "epuck2": MappingProxyType({
        "control_mode": "realtime", "reset_mode": "manual",
        "image_topic": names.TOPIC_IMAGE, "image_transport": "raw", "camera_info_topic": names.TOPIC_CAMERA_INFO,
        "odom_topic": names.TOPIC_ODOM, "victim_topic": names.TOPIC_VICTIM_POSE,
        "command_topic": names.TOPIC_CMD_VEL, "command_type": "twist",
        "wheel_radius": 0.02, "wheel_separation": 0.05685,
    }),
    # webots_ros2_epuck on Jazzy: /camera/image_color 640x480 bgra8 (Ros2Camera), /cmd_vel TwistStamped
    # and /odom from diff_drive_controller (wheel_separation 0.052 x multiplier 1.095), Webots' /clock
    # (run the agent with use_sim_time true), no reset service for reinforcement learning.
    "webots_epuck": MappingProxyType({
        "control_mode": "realtime", "reset_mode": "manual",
        "image_topic": "/camera/image_color", "image_transport": "raw", "camera_info_topic": "/camera/camera_info",
        "odom_topic": "/odom", "victim_topic": names.TOPIC_VICTIM_POSE,
        "command_topic": "/cmd_vel", "command_type": "twist_stamped",
        "wheel_radius": 0.02, "wheel_separation": 0.052 * 1.095,
    }),
})

# Profiles whose robot publishes /clock: the agent's clock (TwistStamped stamps) must follow it.
SIM_TIME_PROFILES = frozenset({"sar_sim", "webots_epuck"})


def profile(name: str) -> Mapping[str, Any]:
    if name not in ROBOT_PROFILES:
        raise ValueError(f"unknown robot_profile '{name}'; known: {', '.join(ROBOT_PROFILES)}")
    return ROBOT_PROFILES[name]

"""Simulator state to ROS messages (a thin adapter: all the numbers come from the pure core)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo
from visualization_msgs.msg import Marker, MarkerArray

from sar_msgs_py import epuck, names
from sar_msgs_py.conversions import yaw_to_quaternion
from sar_sim.arena import ArenaLayout
from sar_sim.camera import Intrinsics
from sar_sim.config import ArenaConfig
from sar_sim.randomization import Appearance
from sar_sim.world import AXLE_HEIGHT, RobotState


def odometry(state: RobotState, stamp: Time, msg: Odometry | None = None) -> Odometry:
    """Ground-truth odometry; fills ``msg`` if given (every field this sets is overwritten, so a
    publisher may reuse one message: building an Odometry costs more than filling it)."""
    msg = Odometry() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = names.FRAME_ODOM
    msg.child_frame_id = names.FRAME_BASE
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = state.x, state.y, AXLE_HEIGHT
    q = yaw_to_quaternion(state.yaw)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    # REP 105: the twist is expressed in the child frame.
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = state.forward_speed, state.lateral_speed
    msg.twist.twist.angular.z = state.yaw_rate
    return msg


def victim_pose(xy: tuple[float, float], stamp: Time, msg: PoseStamped | None = None) -> PoseStamped:
    msg = PoseStamped() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = names.FRAME_ODOM
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xy[0], xy[1], AXLE_HEIGHT
    msg.pose.orientation.w = 1.0
    return msg


def camera_info(intrinsics: Intrinsics, stamp: Time) -> CameraInfo:
    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = names.FRAME_CAMERA_OPTICAL
    msg.width, msg.height = intrinsics.width, intrinsics.height
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = intrinsics.k_matrix()
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = intrinsics.p_matrix()
    return msg


def _marker(ns: str, marker_id: int, shape: int, xyz: tuple[float, float, float], yaw: float,
            scale: tuple[float, float, float], rgba: tuple[float, ...], stamp: Time) -> Marker:
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = names.FRAME_ODOM
    marker.ns, marker.id, marker.type, marker.action = ns, marker_id, shape, Marker.ADD
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = xyz
    q = yaw_to_quaternion(yaw)
    marker.pose.orientation.x, marker.pose.orientation.y, marker.pose.orientation.z, marker.pose.orientation.w = q
    marker.scale.x, marker.scale.y, marker.scale.z = scale
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = rgba
    return marker


def arena_markers(layout: ArenaLayout, arena: ArenaConfig, appearance: Appearance, stamp: Time) -> MarkerArray:
    """Walls, boxes and victim as markers, in the arena's colours, so RViz or Foxglove can draw the scene."""
    msg = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = names.FRAME_ODOM
    msg.markers.append(clear)
    h, t, s = arena.wall_height, arena.wall_thickness, arena.half_size
    length = 2.0 * (s + t)
    walls = (((s + t / 2, 0.0), (t, length)), ((-s - t / 2, 0.0), (t, length)),
             ((0.0, s + t / 2), (length, t)), ((0.0, -s - t / 2), (length, t)))
    for i, ((x, y), (sx, sy)) in enumerate(walls):
        msg.markers.append(_marker("walls", i, Marker.CUBE, (x, y, h / 2), 0.0, (sx, sy, h), appearance.wall_rgbas[i],
                                   stamp))
    for i, box in enumerate(layout.obstacles):
        msg.markers.append(_marker("obstacles", i, Marker.CUBE, (box.x, box.y, box.size / 2), box.yaw,
                                   (box.size, box.size, box.size), appearance.obstacle_rgba, stamp))
    diameter = 2.0 * epuck.BODY_RADIUS
    msg.markers.append(_marker("victim", 0, Marker.CYLINDER, (*layout.victim_xy, epuck.BODY_HEIGHT / 2), 0.0,
                               (diameter, diameter, epuck.BODY_HEIGHT), appearance.victim_rgba, stamp))
    return msg

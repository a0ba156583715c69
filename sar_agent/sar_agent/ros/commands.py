"""``CommandPublisher``: the robot's commands in one of three conventions (``RosEnvConfig.command_type``).

twist: geometry_msgs/Twist; twist_stamped: TwistStamped, stamped on the node's clock; wheels:
std_msgs/Float64MultiArray [left, right] rad/s. The Twists carry the action table's wheel speeds
through the driver's geometry (``wheel_radius``, ``wheel_separation``).
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any

from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from sar_agent.envs import SimulatorLost
from sar_agent.ros.config import COMMAND_TYPES, TWIST_STAMPED, WHEELS, MessageTap, RosEnvConfig
from sar_agent.ros.shutdown import ensure_running, publish
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import twist_stamped, wheel_speeds_to_twist
from sar_msgs_py.epuck import WheelSpeeds


class CommandPublisher:
    def __init__(self, node: Node, config: RosEnvConfig, counters: Counter[str], tap: MessageTap | None) -> None:
        self.node, self.config, self.counters = node, config, counters
        self._tap = tap
        self._command_type = config.resolved_command_type
        self.publisher = node.create_publisher(COMMAND_TYPES[self._command_type], config.command_topic,
                                               qos.COMMAND_QOS)

    def send(self, wheels: WheelSpeeds, stamp_ns: int) -> None:
        """Sends one command; the recorder files it under ``stamp_ns``, the observation it answers."""
        cfg = self.config
        if self._command_type == WHEELS:
            command: Any = Float64MultiArray(data=[wheels.left, wheels.right])
        else:
            command = wheel_speeds_to_twist(wheels, wheel_radius=cfg.wheel_radius, axle_length=cfg.wheel_separation)
            if self._command_type == TWIST_STAMPED:  # stamped now, on the node's clock (sim time under use_sim_time)
                command = twist_stamped(command, self.node.get_clock().now().to_msg(), cfg.command_frame_id)
        publish(self.publisher, command, self.node.context)
        self.counters["commands"] += 1
        if self._tap is not None:
            self._tap(names.TOPIC_CMD_VEL, command, stamp_ns)

    def wait_for_subscriber(self) -> None:
        """Until the simulator's (or robot's) command subscription is matched: reliable QoS only
        delivers to matched readers, so an earlier command would be lost and lockstep would sit out
        a whole observation timeout. Discovery matches each endpoint on its own, so seeing the
        simulator's observations does not imply that it already sees our publisher."""
        deadline = time.monotonic() + self.config.service_timeout
        while self.publisher.get_subscription_count() == 0:
            ensure_running(self.node.context)
            if time.monotonic() >= deadline:
                raise SimulatorLost(f"nothing subscribes to {self.publisher.topic_name} after "
                                    f"{self.config.service_timeout} s (is sim_node running?)")
            time.sleep(0.005)

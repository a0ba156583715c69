"""``GraphGuard``: one sar graph per ROS domain: one camera and one odometry source, and in lockstep
one commander (``GraphConflict`` with the remedy otherwise)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.publisher import Publisher

from sar_agent.ros.config import RosEnvConfig
from sar_agent.ros.shutdown import ensure_running


class GraphConflict(RuntimeError):
    """Another graph's nodes on this ROS domain (a second camera, odometry or command source)."""


class GraphGuard:
    def __init__(self, node: Node, config: RosEnvConfig) -> None:
        self.node, self.config = node, config

    def has_camera(self) -> bool:
        """Whether a camera publishes on the image topic (a quick look, no waiting)."""
        return self.node.count_publishers(self.node.resolve_topic_name(self.config.subscribed_image_topic)) > 0

    def check_alone(self) -> None:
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

    def check_sole_commander(self, command_pub: Publisher) -> None:
        """Lockstep: nobody but us publishes commands, or the simulator steps for none (every
        command steps its world): stop the run with the remedy, the last checkpoint standing."""
        if command_pub.get_subscription_count():
            self._wait_until_alone(command_pub.topic_name, lambda name, count: (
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
            ensure_running(self.node.context)
            time.sleep(0.1)

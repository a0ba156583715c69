"""A shut-down context (Ctrl-C under rclpy's signal handlers) is a shutdown, never a failure."""

from __future__ import annotations

from typing import Any

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException


def ensure_running(context: Context) -> None:
    """A shut-down context (Ctrl-C under rclpy's handlers) ends the episode at once, not as a timeout."""
    if not context.ok():
        raise ExternalShutdownException()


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

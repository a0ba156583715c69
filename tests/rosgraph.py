"""A private rclpy context with an executor spinning in a background thread (as agent_node runs).

Shared by the integration tests that put in-process nodes on the graph.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Iterator

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


@contextlib.contextmanager
def ros_graph() -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    """A context of its own and an executor spinning in a background thread (as agent_node does)."""
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)

    def spin() -> None:
        with contextlib.suppress(ExternalShutdownException):
            executor.spin()

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield context, executor
    finally:
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=10.0)
        for node in list(executor.get_nodes()):
            node.destroy_node()
        rclpy.try_shutdown(context=context)

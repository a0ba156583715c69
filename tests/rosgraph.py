"""A private rclpy context with an executor spinning in a background thread (as agent_node runs).

Shared by the integration tests that put in-process nodes on the graph.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def spin_until(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    """``executor.spin()`` until ``stop`` is set, surviving entities destroyed under it.

    A test that destroys a subscription while the executor waits on it makes that one wait fail
    with InvalidHandle ("destruction was requested"); the next wait no longer holds it. Without
    the retry the spin thread dies, and every later test sharing it hears nothing.
    """
    while executor.context.ok() and not stop.is_set():
        try:
            executor.spin_once(timeout_sec=0.1)
        except InvalidHandle:
            continue
        except ExternalShutdownException:
            return


@contextlib.contextmanager
def ros_graph() -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    """A context of its own and an executor spinning in a background thread (as agent_node does)."""
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    stop = threading.Event()
    thread = threading.Thread(target=spin_until, args=(executor, stop), daemon=True)
    thread.start()
    try:
        yield context, executor
    finally:
        stop.set()
        thread.join(timeout=10.0)
        # Before shutdown, which removes them from the executor: a node left undestroyed keeps its
        # endpoints on the graph for as long as the process lives (the next test would see them).
        nodes = list(executor.get_nodes())
        executor.shutdown(timeout_sec=5.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

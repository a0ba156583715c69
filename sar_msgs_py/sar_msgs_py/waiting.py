"""Taking lockstep messages without an executor turn per message.

Why: rclpy's executors rebuild a wait set over every entity of every node on each turn (parameter
services, timers, clients, guard conditions) and run each callback as a Task. That costs about
150 us of Python per message, and a lockstep step has it on its critical path several times
(one command in, several observation topics out): measured, a Twist ping-pong between two
processes takes 635 us round trip through executors and 337 us through plain wait sets.

``SubscriptionWaiter`` waits on a fixed set of subscriptions through the same rcl wait set that
``rclpy.wait_for_message`` uses, and takes their messages straight into their callbacks.
Subscriptions created in a ``WaiterOnlyGroup`` are never waited on by an executor, so one
thread (the waiter's) owns them and no message is taken twice or raced for. Everything else of
the node (services, timers, parameters, clients) still goes through a normal executor; the
waiter can also watch services, so a request wakes the loop and gets an executor turn at once.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.service import Service
from rclpy.subscription import Subscription


class WaiterOnlyGroup(CallbackGroup):
    """A callback group no executor may run: its subscriptions belong to a ``SubscriptionWaiter``."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class SubscriptionWaiter:
    """Blocks until one of its subscriptions has data, then hands every queued message to its callback.

    ``services`` are only watched: ``wait`` reports that a request is pending and leaves taking it
    to the executor (whose service handling, with its response, is not worth copying).
    """

    def __init__(self, context: Context, subscriptions: Iterable[Subscription],
                 services: Iterable[Service] = ()) -> None:
        self._subscriptions = tuple(subscriptions)
        self._services = tuple(services)
        if not self._subscriptions:
            raise ValueError("a SubscriptionWaiter needs at least one subscription")
        self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 0, 0, 0, len(self._services), 0,
                                        context.handle)
        self.service_ready = False  # set by the last wait: a request waits for an executor turn

    def wait(self, timeout_sec: float, poll_sec: float = 0.0) -> bool:
        """True if a message is ready; False after ``timeout_sec`` (keep it short: Ctrl-C is polled).

        ``poll_sec`` > 0 first checks without blocking, again and again, for up to that long, and
        only then blocks for the rest of ``timeout_sec``. Why: on this kind of VM a thread that
        blocks lets its vCPU halt, and the wake-up plus cold caches cost the next physics step
        about 10 % (measured in sim_node: 3.4-3.6 ms blocking vs 3.15 ms polling per step). A
        lockstep server whose next command is due within a millisecond or two gains by polling.
        """
        if poll_sec > 0.0:
            poll_end = time.monotonic() + min(poll_sec, timeout_sec)
            while True:
                if self._wait_once(0):
                    return True
                if self.service_ready:
                    return False
                if time.monotonic() >= poll_end:
                    break
            timeout_sec = max(0.0, timeout_sec - poll_sec)
        return self._wait_once(max(0, int(timeout_sec * 1e9)))

    def _wait_once(self, timeout_ns: int) -> bool:
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription in self._subscriptions:
            wait_set.add_subscription(subscription.handle)
        for service in self._services:
            wait_set.add_service(service.handle)
        wait_set.wait(timeout_ns)
        self.service_ready = bool(self._services) and bool(wait_set.get_ready_entities("service"))
        return bool(wait_set.get_ready_entities("subscription"))

    def take_all(self) -> int:
        """Runs the callback of every queued message, in subscription order; returns how many."""
        taken = 0
        for subscription in self._subscriptions:
            while True:
                message_and_info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if message_and_info is None:
                    break
                subscription.callback(message_and_info[0])
                taken += 1
        return taken

    def spin_once(self, timeout_sec: float, poll_sec: float = 0.0) -> int:
        """``wait`` then ``take_all``: the number of messages handled (0 on timeout)."""
        return self.take_all() if self.wait(timeout_sec, poll_sec) else 0

"""SubscriptionWaiter and WaiterOnlyGroup: messages reach exactly one taker, in order, and services wake it.

In-process rclpy (two nodes in one context, an executor spinning in a background thread as in
agent_node); no simulator needed.
"""

from __future__ import annotations

import threading
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from sar_msgs_py import qos
from sar_msgs_py.waiting import SubscriptionWaiter, WaiterOnlyGroup

from rosgraph import ros_graph


def wait_for_match(publisher: object, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "subscription never matched"
        time.sleep(0.01)


def test_waiter_takes_every_message_in_order_and_the_executor_none() -> None:
    with ros_graph() as (context, executor):
        node = Node("waiter_probe", context=context)
        executor.add_node(node)  # spun in the background: it must still never run the waiter's group
        by_waiter, by_executor = [], []
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # nothing dropped by either
        sub = node.create_subscription(Int32, "numbers", lambda m: by_waiter.append(m.data), deep,
                                       callback_group=WaiterOnlyGroup())
        node.create_subscription(Int32, "numbers", lambda m: by_executor.append(m.data), deep)
        publisher = node.create_publisher(Int32, "numbers", deep)
        waiter = SubscriptionWaiter(context, [sub])
        wait_for_match(publisher)
        time.sleep(0.2)
        assert waiter.spin_once(0.05) == 0  # nothing yet: a timeout, not an error
        for value in range(200):
            publisher.publish(Int32(data=value))
            deadline = time.monotonic() + 5.0
            while len(by_waiter) <= value:
                assert time.monotonic() < deadline, f"message {value} never taken"
                waiter.spin_once(0.1)
        assert by_waiter == list(range(200))
        # The ordinary subscription on the same topic is served by the executor as usual.
        deadline = time.monotonic() + 5.0
        while len(by_executor) < 200 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert by_executor == list(range(200))


def test_waiter_drains_a_queue_in_one_call() -> None:
    with ros_graph() as (context, executor):
        node = Node("drain_probe", context=context)
        received = []
        depth5 = qos.SENSOR_QOS  # KEEP_LAST 5
        sub = node.create_subscription(Int32, "burst", lambda m: received.append(m.data), depth5,
                                       callback_group=WaiterOnlyGroup())
        publisher = node.create_publisher(Int32, "burst", depth5)
        waiter = SubscriptionWaiter(context, [sub])
        wait_for_match(publisher)
        time.sleep(0.2)
        for value in range(3):
            publisher.publish(Int32(data=value))
        time.sleep(0.2)
        assert waiter.spin_once(1.0) == 3 and received == [0, 1, 2]


def test_a_service_request_wakes_the_waiter_without_being_taken() -> None:
    with ros_graph() as (context, executor):
        server = Node("service_probe", context=context)  # not in the executor: served by hand below
        client_node = Node("client_probe", context=context)
        executor.add_node(client_node)
        sub = server.create_subscription(Int32, "unused", lambda _m: None, qos.SENSOR_QOS,
                                         callback_group=WaiterOnlyGroup())
        served = []
        server.create_service(Trigger, "poke", lambda _req, res: (served.append(1), res)[1])
        waiter = SubscriptionWaiter(context, [sub], server.services)
        client = client_node.create_client(Trigger, "poke")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 5.0
        while not waiter.service_ready:
            assert time.monotonic() < deadline, "the request never woke the waiter"
            assert waiter.spin_once(0.1) == 0
        assert not served  # watched only: answering is the executor's job
        own = SingleThreadedExecutor(context=context)
        own.add_node(server)
        own.spin_once(timeout_sec=1.0)
        deadline = time.monotonic() + 5.0
        while not future.done():
            assert time.monotonic() < deadline, "no response"
            time.sleep(0.01)
        assert served == [1]
        own.remove_node(server)
        server.destroy_node()


def test_a_waiter_needs_a_subscription() -> None:
    with ros_graph() as (context, _executor):
        with pytest.raises(ValueError, match="at least one subscription"):
            SubscriptionWaiter(context, [])


def test_polling_takes_a_message_that_arrives_while_polling_and_keeps_the_timeout() -> None:
    with ros_graph() as (context, executor):
        node = Node("poll_probe", context=context)
        received = []
        sub = node.create_subscription(Int32, "polled", lambda m: received.append(m.data), qos.SENSOR_QOS,
                                       callback_group=WaiterOnlyGroup())
        publisher = node.create_publisher(Int32, "polled", qos.SENSOR_QOS)
        waiter = SubscriptionWaiter(context, [sub])
        wait_for_match(publisher)
        # Nothing comes: polling 0.1 s is part of the 0.3 s timeout, not added to it.
        start = time.monotonic()
        assert waiter.spin_once(0.3, poll_sec=0.1) == 0
        assert 0.25 <= time.monotonic() - start < 1.0
        # A message sent by another thread while the waiter polls is taken by that same call.
        sender = threading.Timer(0.02, lambda: publisher.publish(Int32(data=7)))
        sender.start()
        assert waiter.spin_once(5.0, poll_sec=2.0) == 1 and received == [7]
        sender.join()


def test_a_service_request_ends_polling_at_once() -> None:
    with ros_graph() as (context, executor):
        server = Node("poll_service_probe", context=context)
        client_node = Node("poll_client_probe", context=context)
        executor.add_node(client_node)
        sub = server.create_subscription(Int32, "unused_polled", lambda _m: None, qos.SENSOR_QOS,
                                         callback_group=WaiterOnlyGroup())
        server.create_service(Trigger, "poke_polled", lambda _req, res: res)
        waiter = SubscriptionWaiter(context, [sub], server.services)
        client = client_node.create_client(Trigger, "poke_polled")
        assert client.wait_for_service(timeout_sec=10.0)
        client.call_async(Trigger.Request())
        deadline = time.monotonic() + 5.0
        while not waiter.service_ready:
            assert time.monotonic() < deadline, "the request never woke the waiter"
            start = time.monotonic()
            assert waiter.spin_once(3.0, poll_sec=3.0) == 0
            # Ends with the request (well before the 3 s), whether it saw it polling or blocked.
            assert time.monotonic() - start < 2.0
        server.destroy_node()

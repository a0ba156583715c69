"""``bag_play``: republish a recorded sar bag on the ROS graph (the only rclpy part of bag/).

Recorded CDR bytes are published as they are (``Publisher.publish`` takes bytes), on the
recorded topic names, each with the QoS it was offered with when recorded (the first
recorded profile; rosbag2 does the same when all profiles agree), at the recorded pace
scaled by ``--rate`` (0 = as fast as possible). ``/clock`` is published from the log times
(unless the bag recorded its own), so nodes with ``use_sim_time`` follow the bag.

    bag_play PATH [--rate 1.0] [--topics odom agent/step] [--loop] [--wait-subscribers 5]

Exits 0 at the end of the bag (or on Ctrl-C), 2 if PATH is not a readable bag.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from sar_msgs_py import names

from .common import BagError, topic_matches
from .msg_defs import split_type_name
from .qos_profiles import QosSpec
from .reader import TopicInfo, bag_topics, read_messages

NODE_NAME = "sar_bag_play"
_POLL_S = 0.05  # sleep granularity: keeps Ctrl-C and shutdown responsive
_ACK_TIMEOUT_S = 2.0  # at the end, let reliable subscribers acknowledge the last messages


@dataclass(frozen=True)
class PlayConfig:
    path: Path
    rate: float = 1.0  # 0: as fast as possible
    topics: tuple[str, ...] = ()  # empty: every recorded topic
    loop: bool = False
    wait_subscribers_s: float = 0.0
    clock: bool = True


def qos_profile(spec: QosSpec) -> QoSProfile:
    """An rclpy profile for a recorded offer (deadline/lifespan/liveliness left default)."""
    return QoSProfile(
        history=(HistoryPolicy.KEEP_ALL if spec.history == "keep_all"
                 else HistoryPolicy.KEEP_LAST),
        depth=max(1, spec.depth),
        reliability=(ReliabilityPolicy.BEST_EFFORT if spec.reliability == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE),
    )


def message_class(type_name: str) -> Any:
    """``sensor_msgs/msg/Image`` -> the generated ``sensor_msgs.msg.Image`` class."""
    pkg, kind, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {type_name} is not installed ({exc})") from exc


def select_topics(found: dict[str, TopicInfo], wanted: Sequence[str]) -> dict[str, TopicInfo]:
    if not wanted:
        return dict(found)
    chosen = {n: t for n, t in found.items() if any(topic_matches(n, w) for w in wanted)}
    if not chosen:
        raise BagError(f"no recorded topic matches {list(wanted)} (bag has {sorted(found)})")
    return chosen


class BagPlayer(Node):
    """Publishers for the chosen topics plus /clock, and the paced publishing loop."""

    def __init__(self, config: PlayConfig, topics: dict[str, TopicInfo], **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.config = config
        self._topic_pubs: dict[str, Publisher] = {}
        for name, info in topics.items():
            try:
                msg_type = message_class(info.type_name)
            except BagError as exc:  # like ros2 bag play: skip what cannot be published
                self.get_logger().warning(f"not playing {name}: {exc}")
                continue
            spec = info.qos[0] if info.qos else QosSpec()
            self._topic_pubs[name] = self.create_publisher(msg_type, name, qos_profile(spec))
        if not self._topic_pubs:
            raise BagError("no recorded topic has an installed message type")
        recorded_clock = any(topic_matches(n, names.TOPIC_CLOCK) for n in topics)
        self._clock: Publisher | None = None
        if config.clock and not recorded_clock:
            self._clock = self.create_publisher(Clock, names.TOPIC_CLOCK, QoSProfile(depth=10))
        self._last_clock = -1
        self.published = 0

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every topic publisher has a subscriber, at most ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self._topic_pubs.values()):
                return True
            self._sleep(min(_POLL_S, deadline - time.monotonic()))
        return all(p.get_subscription_count() > 0 for p in self._topic_pubs.values())

    def play(self) -> int:
        """Play the bag once (or forever with ``loop``); returns messages published."""
        while True:
            self._play_once()
            if not self.config.loop:
                break
        self._wait_acked()
        return self.published

    def _play_once(self) -> None:
        wall0: float | None = None
        bag0 = 0
        for message in read_messages(self.config.path, topics=list(self._topic_pubs)):
            publisher = self._topic_pubs.get(message.topic)
            if publisher is None:
                continue
            if wall0 is None:
                wall0, bag0 = time.monotonic(), message.log_time_ns
            self._pace(wall0, (message.log_time_ns - bag0) / 1e9)
            self._publish_clock(message.log_time_ns)
            publisher.publish(message.data)
            self.published += 1

    def _pace(self, wall0: float, bag_offset_s: float) -> None:
        if self.config.rate <= 0:
            self._check_ok()
            return
        target = wall0 + bag_offset_s / self.config.rate
        while (remaining := target - time.monotonic()) > 0:
            self._sleep(min(remaining, _POLL_S))
        self._check_ok()

    def _publish_clock(self, log_time_ns: int) -> None:
        if self._clock is None or log_time_ns <= self._last_clock:
            return
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(log_time_ns, 1_000_000_000)
        self._clock.publish(msg)
        self._last_clock = log_time_ns

    def _wait_acked(self) -> None:
        timeout = Duration(seconds=_ACK_TIMEOUT_S)
        for publisher in self._topic_pubs.values():
            publisher.wait_for_all_acked(timeout)

    def _sleep(self, seconds: float) -> None:
        self._check_ok()
        if seconds > 0:
            time.sleep(seconds)

    def _check_ok(self) -> None:
        if not self.context.ok():
            raise ExternalShutdownException()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag_play", description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="bag folder or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="playback speed factor (0 = as fast as possible)")
    parser.add_argument("--topics", nargs="+", default=[],
                        help="topics to play (default: all; relative names match namespaces)")
    parser.add_argument("--loop", action="store_true", help="play the bag again and again")
    parser.add_argument("--wait-subscribers", type=float, default=0.0, metavar="SECONDS",
                        help="before playing, wait up to SECONDS for every topic to have a "
                             "subscriber")
    parser.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    return parser


def _config(argv: Sequence[str]) -> PlayConfig:
    args = _parser().parse_args(list(argv))
    if args.rate < 0:
        raise BagError("--rate must be >= 0")
    return PlayConfig(args.path, args.rate, tuple(args.topics), args.loop,
                      max(0.0, args.wait_subscribers), not args.no_clock)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        config = _config(remove_ros_args(["bag_play", *argv])[1:])
        topics = select_topics(bag_topics(config.path), config.topics)
    except BagError as exc:
        print(f"bag_play: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=["bag_play", *argv])
    node: BagPlayer | None = None
    try:
        node = BagPlayer(config, topics)
        if config.wait_subscribers_s > 0 and not node.wait_for_subscribers(
                config.wait_subscribers_s):
            node.get_logger().warning("not every topic has a subscriber; playing anyway")
        count = node.play()
        node.get_logger().info(f"played {count} messages from {config.path}")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BagError as exc:
        print(f"bag_play: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())

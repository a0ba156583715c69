"""Bag layer of sar: rosbag2-compatible MCAP recording, reading, reporting and playback.

The pure core (no rclpy) is importable from here; ``sar_agent.bag.play`` is the only module
that needs rclpy and is not imported by this package.
"""

from .common import BagError
from .msg_defs import message_definition, type_hash
from .reader import (
    BagMessage,
    ChannelInfo,
    FileReport,
    ReadReport,
    TopicInfo,
    bag_topics,
    read_all,
    read_messages,
)
from .writer import BagWriter, QosSpec, RecordPolicy, WriterConfig

__all__ = [
    "BagError", "BagMessage", "BagWriter", "ChannelInfo", "FileReport", "QosSpec",
    "ReadReport", "RecordPolicy", "TopicInfo", "WriterConfig", "bag_topics",
    "message_definition", "read_all", "read_messages", "type_hash",
]

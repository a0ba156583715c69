"""Bag layer of sar: rosbag2-compatible MCAP recording, reading, reporting and playback.

The pure core (no rclpy) is importable from here; ``sar_agent.bag.play`` is the only module
that needs rclpy and is not imported by this package.
"""

from .common import BagError
from .mcap_file import WriterConfig
from .messages import BagMessage, ChannelInfo, TopicInfo
from .msg_defs import message_definition, type_hash
from .qos_profiles import QosSpec
from .read_report import FileReport, ReadReport
from .reader import bag_topics, read_all, read_messages
from .record_policy import RecordPolicy
from .writer import BagWriter

__all__ = [
    "BagError", "BagMessage", "BagWriter", "ChannelInfo", "FileReport", "QosSpec",
    "ReadReport", "RecordPolicy", "TopicInfo", "WriterConfig", "bag_topics",
    "message_definition", "read_all", "read_messages", "type_hash",
]

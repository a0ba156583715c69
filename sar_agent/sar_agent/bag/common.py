"""Small pieces shared by the bag writer, reader, report and player (no rclpy)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

METADATA_FILE = "metadata.yaml"
METADATA_KEY = "rosbag2_bagfile_information"
METADATA_VERSION = 9  # rosbag2 on Jazzy
STORAGE_ID = "mcap"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SERIALIZATION_FORMAT = "cdr"
QOS_KEY = "offered_qos_profiles"
HASH_KEY = "topic_type_hash"
# Our own MCAP metadata record, written first in every file so even a crashed file says what it is.
SAR_RECORD = "sar_bag"
MCAP_MAGIC = b"\x89MCAP0\r\n"

_INDEX = re.compile(r"_(\d+)\.mcap$")


class BagError(Exception):
    """A path that is not a readable bag, or a bag that cannot be written as asked."""


def absolute_topic(name: str) -> str:
    """rosbag2 stores fully qualified names: ``image_raw`` -> ``/image_raw``."""
    if not name or name.strip("/") == "":
        raise BagError(f"bad topic name {name!r}")
    return name if name.startswith("/") else f"/{name}"


def topic_matches(recorded: str, wanted: str) -> bool:
    """A recorded name matches a relative one in the root namespace or in any namespace.

    ``/robot1/odom`` matches ``odom`` (the sar graph uses relative names, so a namespaced run
    records them prefixed); an absolute ``wanted`` must match exactly.
    """
    if wanted.startswith("/"):
        return recorded == wanted
    return recorded == f"/{wanted}" or recorded.endswith(f"/{wanted}")


def file_index(path: Path | str) -> int:
    """The split index of ``<bag>_<index>.mcap`` (-1 when the name has none)."""
    match = _INDEX.search(str(path))
    return int(match.group(1)) if match else -1


def dump_yaml(data: Any) -> str:
    """YAML in rosbag2's layout: keys in insertion order, block style."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, allow_unicode=True)

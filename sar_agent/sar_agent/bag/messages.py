"""Recorded channels and messages, and their decoding (pure Python, no rclpy).

Messages are decoded lazily (``BagMessage.decode()``) with mcap_ros2's pure-Python decoder
factory from the ``ros2msg`` schema stored in the file.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from .common import BagError
from .qos_profiles import QosSpec, parse_qos_profiles


@dataclass(frozen=True)
class ChannelInfo:
    """One recorded topic as its MCAP channel and schema describe it."""

    topic: str
    type_name: str
    message_encoding: str
    schema_encoding: str
    schema_text: str = field(repr=False)
    offered_qos_profiles: str = field(repr=False)
    type_hash: str

    def qos(self) -> list[QosSpec]:
        return parse_qos_profiles(self.offered_qos_profiles)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: raw CDR bytes plus where and when it was recorded."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes = field(repr=False)
    file: str
    channel: ChannelInfo = field(repr=False, compare=False)

    def decode(self) -> Any:
        """The message as an mcap_ros2 dynamic object (attribute access like rclpy's)."""
        decoder = _decoder(self.channel.type_name, self.channel.schema_encoding,
                           self.channel.schema_text)
        return decoder(self.data)


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag, from metadata.yaml or the channel records."""

    name: str
    type_name: str
    qos: tuple[QosSpec, ...]
    type_hash: str
    message_count: int | None  # None when only known from a file metadata.yaml does not list


@functools.lru_cache(maxsize=64)
def _decoder(type_name: str, encoding: str, text: str) -> Callable[[bytes], Any]:
    # One decoder per distinct schema text: DecoderFactory caches by schema id, which repeats
    # across files, so each distinct text gets its own factory and a synthetic id.
    schema = Schema(id=1, name=type_name, encoding=encoding, data=text.encode("utf-8"))
    decoder = DecoderFactory().decoder_for("cdr", schema)
    if decoder is None:
        raise BagError(f"cannot decode {type_name}: schema encoding {encoding!r} is not ros2msg")
    return decoder

"""One MCAP file of a bag as it is written: schemas, channels, messages (pure Python, no rclpy).

The raw ``mcap.writer.Writer`` is used (not ``mcap_ros2.writer``) because rosbag2 needs channel
metadata (``offered_qos_profiles``, ``topic_type_hash``). Messages arrive already serialized
(CDR, with encapsulation header). Output goes through an unbuffered sink, so each completed
chunk reaches the OS at once; ``WriterConfig.flush_interval_s`` closes the open chunk every so
often (wall clock) to bound what a crash loses when messages are small and chunks fill slowly.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from . import msg_defs
from .common import HASH_KEY, MESSAGE_ENCODING, PROFILE, QOS_KEY, SAR_RECORD, SCHEMA_ENCODING
from .metadata import FileStats, TopicEntry
from .qos_profiles import qos_profiles_yaml

_COMPRESSION = {
    "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE,
}


@dataclass(frozen=True)
class WriterConfig:
    """How files are written."""

    chunk_size: int = 1 << 20  # 1 MiB: a crashed file keeps all but its last < 1 MiB
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    flush_interval_s: float | None = 30.0  # close the open chunk this often (wall clock)
    fsync: bool = True  # fsync each finished file and metadata.yaml
    ros_distro: str = "jazzy"

    def __post_init__(self) -> None:
        if self.chunk_size < 1:
            raise ValueError("chunk_size must be >= 1")
        if self.compression not in _COMPRESSION:
            raise ValueError(f"bad compression {self.compression!r}")


class _Sink:
    """Unbuffered, position-tracking sink: each chunk the MCAP writer emits hits the OS now.

    A plain object on purpose: a RawIOBase would make mcap wrap it in a BufferedWriter (whose
    buffer a SIGKILL loses), so only the methods the writer calls exist (write, tell, flush).
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self, fsync: bool) -> None:
        if fsync:
            os.fsync(self._fd)
        os.close(self._fd)


class McapFile:
    """An open ``<bag>_<i>.mcap``: its MCAP writer over an unbuffered sink, channels and stats.

    Creating one creates the file (``O_EXCL``) and writes nothing; :meth:`start` writes the
    header, the ``sar_bag`` metadata record and the topics' schemas and channels.
    """

    def __init__(self, path: Path, label: str, config: WriterConfig) -> None:
        self.config = config
        self._sink = _Sink(path)
        self.stats = FileStats(path.name, label)  # before the first write: a failed one names this file
        self._mcap = McapWriter(
            self._sink,  # type: ignore[arg-type]  # duck-typed stream
            chunk_size=config.chunk_size,
            compression=_COMPRESSION[config.compression],
        )
        self._channels: dict[str, int] = {}
        self._last_flush = 0.0

    def start(self, topics: Iterable[TopicEntry]) -> None:
        """Write the header, the label record and every topic's schema and channel."""
        self._mcap.start(profile=PROFILE, library="sar_agent.bag")
        self._mcap.add_metadata(SAR_RECORD, {"label": self.stats.label, "file": self.stats.path})
        for entry in topics:
            self.register(entry)
        self._last_flush = time.monotonic()

    def register(self, entry: TopicEntry) -> None:
        """The topic's ``ros2msg`` schema and its channel with rosbag2's channel metadata."""
        schema = self._mcap.register_schema(
            name=entry.type_name,
            encoding=SCHEMA_ENCODING,
            data=msg_defs.message_definition(entry.type_name).encode("utf-8"),
        )
        self._channels[entry.name] = self._mcap.register_channel(
            topic=entry.name,
            message_encoding=MESSAGE_ENCODING,
            schema_id=schema,
            metadata={QOS_KEY: qos_profiles_yaml(entry.qos), HASH_KEY: entry.type_hash},
        )

    def has_channel(self, topic: str) -> bool:
        return topic in self._channels

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int) -> None:
        """Append one serialized message of a registered topic."""
        self._mcap.add_message(self._channels[topic], int(log_time_ns), bytes(data), int(publish_time_ns),
                               sequence)
        self.stats.add(topic, int(log_time_ns))

    def flush(self) -> None:
        """Close the open chunk now, so everything written so far survives a crash."""
        self._mcap.flush()
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> None:
        """Flush when ``flush_interval_s`` has passed since the last flush."""
        interval = self.config.flush_interval_s
        if interval is not None and time.monotonic() - self._last_flush >= interval:
            self.flush()

    def finish(self) -> None:
        """Write the summary and footer, then close the file (fsync'd if configured)."""
        self._mcap.finish()
        self._sink.close(self.config.fsync)

    def drop(self) -> None:
        """Close the file without finishing it (the caller deletes or abandons it)."""
        self._sink.close(fsync=False)

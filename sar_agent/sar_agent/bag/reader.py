"""Read rosbag2 MCAP bags, including the partial file a crash leaves (pure Python, no rclpy).

``read_messages(path)`` takes a bag folder (the files metadata.yaml lists, in order, then any
``.mcap`` in the folder that it does not list yet, such as the file that was open when the
recorder died) or a single ``.mcap`` file. Files are streamed front to back (the MCAP
non-seeking path), so a file without a summary or footer yields every message up to its last
complete chunk; what could not be read is recorded in a :class:`ReadReport`.

Messages are decoded lazily (``BagMessage.decode()``) with mcap_ros2's pure-Python decoder
factory from the ``ros2msg`` schema stored in the file.

The parts: ``bag_files`` finds a bag's files and reads its metadata.yaml, ``mcap_stream``
reads one file, ``messages`` holds the channels and messages and decodes them, and
``read_report`` says what was read; the names callers import from here are re-exported.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from .bag_files import BagFile, bag_files, read_metadata
from .common import BagError, absolute_topic
from .mcap_stream import FileState, read_file
from .messages import BagMessage, ChannelInfo, TopicInfo
from .qos_profiles import QosSpec, parse_qos_profiles
from .read_report import FileReport, ReadReport

__all__ = [
    "BagError", "BagFile", "BagMessage", "ChannelInfo", "FileReport", "QosSpec", "ReadReport", "TopicInfo",
    "bag_files", "bag_topics", "parse_qos_profiles", "read_all", "read_messages", "read_metadata",
]


def read_messages(
    path: str | Path,
    *,
    topics: Collection[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    report: ReadReport | None = None,
) -> Iterator[BagMessage]:
    """Every message of a bag folder or ``.mcap`` file, file by file, in file order.

    ``topics`` keeps only those topics (relative names also match namespaced recordings);
    ``start_ns``/``end_ns`` keep log times in ``[start_ns, end_ns)`` and skip whole files and
    chunks outside it. ``report`` (if given) is filled in as files are read.

    Raises BagError for a path that is not a bag, a file that is not MCAP, or a bag that holds
    no message at all (raised after the last file, so a partial read still yields first).
    """
    files = bag_files(path)
    report = report if report is not None else ReadReport(str(path))
    seen = 0
    for bag_file in files:
        file_report = FileReport(str(bag_file.path), bag_file.listed)
        report.files.append(file_report)
        if _outside(bag_file, start_ns, end_ns):
            file_report.complete, file_report.messages = True, 0
            seen += bag_file.count or 0
            continue
        if not bag_file.path.is_file():
            file_report.reason = "listed in metadata.yaml but missing"
            continue
        state = FileState(bag_file.path.name, topics, start_ns, end_ns)
        yield from read_file(bag_file, state, file_report)
        seen += file_report.messages + state.filtered_chunks  # a chunk holds >= 1 message
    if seen == 0:
        raise BagError(f"{path}: empty bag (no messages)")


def _outside(bag_file: BagFile, start_ns: int | None, end_ns: int | None) -> bool:
    if bag_file.start_ns is None or bag_file.end_ns is None or not bag_file.count:
        return False
    return ((start_ns is not None and bag_file.end_ns < start_ns)
            or (end_ns is not None and bag_file.start_ns >= end_ns))


def read_all(path: str | Path, **filters: Any) -> tuple[list[BagMessage], ReadReport]:
    """All (filtered) messages in memory plus the report: for small bags and tests."""
    report = ReadReport(str(path))
    messages = list(read_messages(path, report=report, **filters))
    return messages, report


def bag_topics(path: str | Path) -> dict[str, TopicInfo]:
    """Topics of a bag: metadata.yaml's, plus those of files it does not list (scanned)."""
    root = Path(path)
    found: dict[str, TopicInfo] = {}
    info = read_metadata(root) if root.is_dir() else None
    for item in (info or {}).get("topics_with_message_count") or []:
        meta = item["topic_metadata"]
        name = absolute_topic(str(meta["name"]))
        found[name] = TopicInfo(
            name, str(meta["type"]), tuple(parse_qos_profiles(meta.get("offered_qos_profiles"))),
            str(meta.get("type_description_hash") or ""), int(item.get("message_count") or 0))
    for bag_file in bag_files(root):
        if bag_file.listed or not bag_file.path.is_file():
            continue
        for channel in _scan_channels(bag_file):
            if channel.topic not in found:
                found[channel.topic] = TopicInfo(channel.topic, channel.type_name,
                                                 tuple(channel.qos()), channel.type_hash, None)
    return found


def _scan_channels(bag_file: BagFile) -> list[ChannelInfo]:
    state = FileState(bag_file.path.name, None, None, None)
    for _ in read_file(bag_file, state, FileReport(str(bag_file.path), bag_file.listed)):
        pass
    return [c for c in state.channels.values() if c is not None]

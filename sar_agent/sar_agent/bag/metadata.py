"""What a bag folder's metadata.yaml lists, as the writer keeps it (pure Python, no rclpy).

rosbag2 (Jazzy, metadata version 9) lists every file of a bag with its time range and message
count, and every topic with its type, offered QoS profiles and type hash. The writer holds
that list here, rewrites metadata.yaml from it after each finished file, and reads it back to
continue an existing bag. The label each file was begun with travels in ``custom_data``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sar_agent.atomic import write_text_atomically

from .common import (
    METADATA_FILE,
    METADATA_KEY,
    METADATA_VERSION,
    SERIALIZATION_FORMAT,
    STORAGE_ID,
    BagError,
    absolute_topic,
    dump_yaml,
)
from .qos_profiles import QosSpec, parse_qos_profiles

# custom_data key holding {file name: begin_file label} as JSON (custom_data is str -> str).
LABELS_KEY = "sar.file_labels"


@dataclass
class TopicEntry:
    """A declared topic and its message count (finished and open files)."""

    name: str
    type_name: str
    qos: tuple[QosSpec, ...]
    type_hash: str
    count: int = 0


@dataclass
class FileStats:
    """One file of the bag: its name, label, message count, time range and per-topic counts."""

    path: str
    label: str
    count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    topics: dict[str, int] = field(default_factory=dict)

    def add(self, topic: str, log_time_ns: int) -> None:
        self.count += 1
        self.topics[topic] = self.topics.get(topic, 0) + 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)

    def info(self) -> dict[str, Any]:
        start = self.start_ns or 0
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": (self.end_ns or start) - start},
            "message_count": self.count,
        }


class BagMetadata:
    """Declared topics, finished files and custom data: the content of metadata.yaml."""

    def __init__(self, custom_data: Mapping[str, str] | None = None) -> None:
        self.custom: dict[str, str] = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.topics: dict[str, TopicEntry] = {}
        self.files: list[FileStats] = []
        self.finished: dict[str, int] = {}  # per-topic counts of finished files

    # -- bookkeeping --------------------------------------------------------------------------

    def uncount(self, stats: FileStats) -> None:
        """Take a file's messages out of the topic counts (the file will not be listed)."""
        for name, count in stats.topics.items():
            self.topics[name].count -= count

    def add_finished(self, stats: FileStats) -> None:
        """List a finished file."""
        self.files.append(stats)
        for name, count in stats.topics.items():
            self.finished[name] = self.finished.get(name, 0) + count

    def take_back(self, label: str) -> FileStats | None:
        """Unlist the last finished file labelled ``label`` (None if there is none)."""
        found = next((f for f in reversed(self.files) if f.label == label), None)
        if found is None:
            return None
        self.files.remove(found)
        for name, count in found.topics.items():
            self.topics[name].count -= count
            self.finished[name] = self.finished.get(name, 0) - count
        return found

    def last_label(self) -> str:
        """The label of the last finished file ("" when there is none or it has no label)."""
        return self.files[-1].label if self.files else ""

    # -- metadata.yaml ------------------------------------------------------------------------

    def to_dict(self, ros_distro: str) -> dict[str, Any]:
        """The whole metadata.yaml mapping, in rosbag2's key order."""
        files = self.files
        starts = [f.start_ns for f in files if f.start_ns is not None]
        ends = [f.end_ns for f in files if f.end_ns is not None]
        start = min(starts) if starts else 0
        info: dict[str, Any] = {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f.count for f in files),
            "topics_with_message_count": [self._topic_info(t) for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in files],
            "files": [f.info() for f in files],
            "custom_data": self._custom_data() or None,
            "ros_distro": ros_distro,
        }
        return {METADATA_KEY: info}

    def write(self, folder: Path, ros_distro: str, fsync: bool) -> None:
        """Rewrite ``<folder>/metadata.yaml`` atomically."""
        text = dump_yaml(self.to_dict(ros_distro))
        write_text_atomically(folder / METADATA_FILE, text, fsync)

    def _custom_data(self) -> dict[str, str]:
        data = dict(self.custom)
        labels = {f.path: f.label for f in self.files if f.label}
        if labels:
            data[LABELS_KEY] = json.dumps(labels, sort_keys=True)
        return data

    def _topic_info(self, topic: TopicEntry) -> dict[str, Any]:
        # Counts in metadata.yaml cover finished files only (what a reader will find listed).
        count = self.finished.get(topic.name, 0)
        return {
            "topic_metadata": {
                "name": topic.name,
                "type": topic.type_name,
                "serialization_format": SERIALIZATION_FORMAT,
                "offered_qos_profiles": [q.to_dict() for q in topic.qos],
                "type_description_hash": topic.type_hash,
            },
            "message_count": count,
        }

    # -- continuing a bag ---------------------------------------------------------------------

    def load(self, path: Path) -> None:
        """Take topics, files, labels and custom data from an existing metadata.yaml."""
        try:
            info = yaml.safe_load(path.read_text("utf-8"))[METADATA_KEY]
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"cannot append to {path.parent}: bad {METADATA_FILE} ({exc})") from exc
        for item in info.get("topics_with_message_count") or []:
            self._load_topic(item)
        for item in info.get("files") or []:
            start = int(item["starting_time"]["nanoseconds_since_epoch"])
            stats = FileStats(item["path"], "", int(item["message_count"]), start,
                              start + int(item["duration"]["nanoseconds"]))
            self.files.append(stats)
        custom = dict(info.get("custom_data") or {})
        labels = json.loads(custom.pop(LABELS_KEY, "{}"))
        self.custom.update({str(k): str(v) for k, v in custom.items()})
        for stats in self.files:
            stats.label = str(labels.get(stats.path, ""))

    def _load_topic(self, item: Mapping[str, Any]) -> None:
        meta = item["topic_metadata"]
        qos = tuple(parse_qos_profiles(meta.get("offered_qos_profiles"))) or (QosSpec(),)
        name = absolute_topic(meta["name"])
        self.topics[name] = TopicEntry(
            name, meta["type"], qos, meta.get("type_description_hash") or "",
            int(item.get("message_count") or 0),
        )
        self.finished[name] = self.topics[name].count

"""rosbag2-compatible MCAP bag writer (pure Python: takes already-serialized CDR bytes).

A bag is a folder holding ``<name>_<i>.mcap`` files plus ``metadata.yaml``, exactly as
``ros2 bag record -s mcap`` writes it on Jazzy, so ``ros2 bag info/play``, Foxglove and the
rosbags library read it. Every finished file is listed in metadata.yaml, which is rewritten
atomically after each file: a crash (even SIGKILL) leaves every earlier file complete and
listed, and the open file partial but readable up to its last completed chunk.

Design notes
- The raw ``mcap.writer.Writer`` is used (not ``mcap_ros2.writer``) because rosbag2 needs
  channel metadata (``offered_qos_profiles``, ``topic_type_hash``).
- Output goes through an unbuffered file object, so each completed chunk reaches the OS at
  once; ``WriterConfig.flush_interval_s`` closes the open chunk every so often (wall clock)
  to bound what a crash loses when messages are small and chunks fill slowly.
- ``RecordPolicy`` decides what a recorder keeps; its default keeps a 400-episode run small.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from sar_agent.atomic import write_text_atomically
from sar_msgs_py import names

from . import msg_defs
from .common import (
    HASH_KEY,
    MESSAGE_ENCODING,
    METADATA_FILE,
    METADATA_KEY,
    METADATA_VERSION,
    PROFILE,
    QOS_KEY,
    SAR_RECORD,
    SCHEMA_ENCODING,
    SERIALIZATION_FORMAT,
    STORAGE_ID,
    BagError,
    absolute_topic,
    file_index,
)

# RMW_DURATION_INFINITE as rosbag2 Jazzy writes it for "no deadline/lifespan/lease".
# custom_data key holding {file name: begin_file label} as JSON (custom_data is str -> str).
LABELS_KEY = "sar.file_labels"

INFINITE_DURATION: dict[str, int] = {"sec": 9223372036, "nsec": 854775807}

History = Literal["keep_last", "keep_all"]
Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]

# rmw enum values, for metadata version <= 8 files that store numbers instead of words.
_HISTORY_INTS = {1: "keep_last", 2: "keep_all"}
_RELIABILITY_INTS = {1: "reliable", 2: "best_effort"}
_DURABILITY_INTS = {1: "transient_local", 2: "volatile"}


@dataclass(frozen=True)
class QosSpec:
    """The QoS a topic was offered with (the parts that matter for playback)."""

    history: History = "keep_last"
    depth: int = 10
    reliability: Reliability = "reliable"
    durability: Durability = "volatile"

    def __post_init__(self) -> None:
        if self.history not in ("keep_last", "keep_all"):
            raise ValueError(f"bad history {self.history!r}")
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"bad reliability {self.reliability!r}")
        if self.durability not in ("volatile", "transient_local"):
            raise ValueError(f"bad durability {self.durability!r}")
        if self.depth < 0:
            raise ValueError(f"bad depth {self.depth}")

    @classmethod
    def sensor_data(cls) -> QosSpec:
        """rclpy's qos_profile_sensor_data: keep-last 5, best effort, volatile."""
        return cls(depth=5, reliability="best_effort")

    @classmethod
    def latched(cls, depth: int = 1) -> QosSpec:
        """Reliable transient-local, for once-per-episode topics such as arena_markers."""
        return cls(depth=depth, durability="transient_local")

    def to_dict(self) -> dict[str, Any]:
        """The rosbag2 metadata version 9 form (words, every field, rosbag2's key order)."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(INFINITE_DURATION),
            "lifespan": dict(INFINITE_DURATION),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(INFINITE_DURATION),
            "avoid_ros_namespace_conventions": False,
        }

    @classmethod
    def from_dict(cls, item: Mapping[str, Any]) -> QosSpec:
        """Parse one recorded profile (words or rmw numbers; unknown values -> defaults)."""
        history = _word(item.get("history"), _HISTORY_INTS, "keep_last")
        reliability = _word(item.get("reliability"), _RELIABILITY_INTS, "reliable")
        durability = _word(item.get("durability"), _DURABILITY_INTS, "volatile")
        depth = int(item.get("depth") or 0)
        if history == "keep_last" and depth <= 0:
            depth = 10  # recorded "unknown/0" history: fall back to rclpy's usual depth
        return cls(history, depth, reliability, durability)  # type: ignore[arg-type]


def _word(value: Any, numbers: Mapping[int, str], default: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return numbers.get(value, default)
    if isinstance(value, str) and value in numbers.values():
        return value
    return default


def qos_profiles_yaml(profiles: Sequence[QosSpec]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (a YAML list, as yaml-cpp dumps)."""
    return _dump_yaml([p.to_dict() for p in profiles]).rstrip("\n")


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosSpec]:
    """Inverse of :func:`qos_profiles_yaml`; also takes the list form of metadata.yaml v9."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(items, list):
        raise BagError(f"offered_qos_profiles is not a list: {value!r}")
    return [QosSpec.from_dict(item) for item in items if isinstance(item, Mapping)]


def _dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, allow_unicode=True)


RecordMode = Literal["all", "light", "eval_only", "off"]


@dataclass(frozen=True)
class RecordPolicy:
    """What a recorder keeps, per topic and episode.

    - ``all``: every topic, every episode.
    - ``light`` (default): every topic except ``image_raw``; camera frames only on every
      ``frames_every``-th training episode (0, 25, 50, ...) and on every evaluation episode.
    - ``eval_only``: evaluation episodes only (all their topics).
    - ``off``: nothing.

    Size of the default for a 400-episode run (~150k steps, ~375 per episode), measured with
    the realistic messages of tests/bagtools.py written by BagWriter (1 MiB zstd chunks):
    per step odom 724 B + agent/step 275 B + victim_pose 84 B + cmd_vel 52 B (CDR) + 31 B of
    MCAP record each = 1.26 kB raw, 0.78 kB on disk; a 52x39 rgb8 frame adds 6.15 kB raw,
    ~3.9 kB on disk (noisy synthetic frames; flat-shaded renders compress better).

    - every topic but images: 150k x 0.78 kB ~= 117 MB (189 MB raw), arena_markers 2.4 MB;
    - frames on 16 of 400 training episodes: 6k frames x 3.9 kB ~= 23 MB;
    - frames on evaluation episodes: ~1.5 MB per 375-step episode (20 episodes ~= 29 MB).

    So ``light`` ~= 170 MB for 20 evaluation episodes and stays under 300 MB up to ~100 of
    them; ``all`` would be ~700 MB (150k frames), the reason images are thinned.
    """

    mode: RecordMode = "light"
    frames_every: int = 25
    image_topic: str = names.TOPIC_IMAGE

    def __post_init__(self) -> None:
        if self.mode not in ("all", "light", "eval_only", "off"):
            raise ValueError(f"bad record mode {self.mode!r}")
        if self.frames_every < 1:
            raise ValueError("frames_every must be >= 1")

    def records(self, topic: str, episode: int, is_eval: bool) -> bool:
        """True when ``topic`` should be recorded during ``episode`` (0-based)."""
        if self.mode == "off":
            return False
        if self.mode == "all":
            return True
        if self.mode == "eval_only":
            return is_eval
        if topic.lstrip("/") != self.image_topic.lstrip("/"):
            return True
        return is_eval or episode % self.frames_every == 0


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


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: tuple[QosSpec, ...]
    type_hash: str
    count: int = 0


@dataclass
class _FileStats:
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


class BagWriter:
    """Writes a rosbag2 bag folder of MCAP files, one ``begin_file``/``end_file`` pair each.

    Usage::

        with BagWriter() as bag:
            bag.open("bags/run1")
            bag.add_topic("odom", "nav_msgs/msg/Odometry", QosSpec())
            bag.begin_file("train episode 0")
            bag.write("odom", serialize_message(msg), stamp_ns)
            bag.end_file()
    """

    def __init__(
        self, config: WriterConfig = WriterConfig(), custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.config = config
        self._custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._folder: Path | None = None
        self._topics: dict[str, _Topic] = {}
        self._files: list[_FileStats] = []
        self._finished: dict[str, int] = {}  # per-topic counts of finished files
        self._next_index = 0
        self._mcap: McapWriter | None = None
        self._sink: _Sink | None = None
        self._current: _FileStats | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._last_flush = 0.0

    # -- life cycle ---------------------------------------------------------------------------

    def open(self, folder: str | os.PathLike[str], *, append: bool = False) -> None:
        """Start a bag in ``folder`` (created; must be new or empty unless ``append``).

        With ``append`` an existing bag is continued: its finished files and topic counts are
        kept and new files get the next free index. A file metadata.yaml does not list (the
        episode a crash broke off, which a resumed run records again) is dropped.
        """
        if self._folder is not None:
            raise BagError(f"writer already open on {self._folder}")
        path = Path(folder)
        existing = path.is_dir() and any(path.iterdir())
        if existing and not append:
            raise BagError(f"bag folder {path} already exists and is not empty")
        path.mkdir(parents=True, exist_ok=True)
        self._folder = path
        if existing:
            self._load_existing(path)

    def discard_file(self) -> None:
        """Drop the open file (an episode that will be recorded again): deleted, never listed."""
        if self._sink is None or self._current is None:
            return
        path = self._require_folder() / self._current.path
        for name, count in self._current.topics.items():
            self._topics[name].count -= count
        self._mcap, self._current = None, None
        sink, self._sink = self._sink, None
        try:
            sink.close(fsync=False)
        finally:
            path.unlink(missing_ok=True)
            self._next_index -= 1  # the name is free again

    def remove_file(self, label: str) -> bool:
        """Take back the last finished file labelled ``label`` (an episode that will be recorded
        again): unlisted first (metadata.yaml rewritten), then deleted. False if there is none."""
        folder = self._require_folder()
        found = next((f for f in reversed(self._files) if f.label == label), None)
        if found is None:
            return False
        self._files.remove(found)
        for name, count in found.topics.items():
            self._topics[name].count -= count
            self._finished[name] = self._finished.get(name, 0) - count
        self._write_metadata()
        (folder / found.path).unlink(missing_ok=True)
        return True

    def remove_trailing(self, recorded_again: Callable[[str], bool]) -> list[str]:
        """Take back, from the last finished file backwards, every file whose label ``recorded_again``
        says will be recorded again, up to the first one it does not; returns their labels, last first.
        A run resumed from a checkpoint redoes the episodes after it: a process killed after an
        episode's file was finished but before its checkpoint was written leaves such files behind."""
        removed: list[str] = []
        while self._files and self._files[-1].label and recorded_again(self._files[-1].label):
            label = self._files[-1].label
            self.remove_file(label)
            removed.append(label)
        return removed

    def abandon(self) -> None:
        """After a failed write (a full disk): let go of the open file as it is, writing nothing more."""
        sink, self._sink, self._mcap, self._current, self._folder = self._sink, None, None, None, None
        if sink is not None:
            try:
                sink.close(fsync=False)
            except OSError:
                pass

    def close(self) -> None:
        """Finish the open file (if any) and write the final metadata.yaml."""
        if self._folder is None:
            return
        if self._mcap is not None:
            self.end_file()
        else:
            self._write_metadata()
        self._folder = None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- topics -------------------------------------------------------------------------------

    def add_topic(
        self, name: str, type_name: str, qos: QosSpec | Sequence[QosSpec] = QosSpec(),
    ) -> str:
        """Declare a topic (returns its absolute name). Re-adding the same type is a no-op."""
        topic = absolute_topic(name)
        profiles = (qos,) if isinstance(qos, QosSpec) else tuple(qos)
        known = self._topics.get(topic)
        if known is not None:
            if known.type_name != type_name:
                raise BagError(f"{topic} already has type {known.type_name}, not {type_name}")
            return topic
        msg_defs.message_definition(type_name)  # fail now, not at the next begin_file
        entry = _Topic(topic, type_name, profiles, msg_defs.type_hash(type_name) or "")
        self._topics[topic] = entry
        if self._mcap is not None:
            self._register(entry)
        return topic

    @property
    def topics(self) -> dict[str, int]:
        """Message count per declared topic (finished and open files)."""
        return {name: t.count for name, t in self._topics.items()}

    @property
    def folder(self) -> Path | None:
        return self._folder

    @property
    def file_open(self) -> bool:
        return self._mcap is not None

    @property
    def current_file(self) -> Path | None:
        """The file being written, if any."""
        if self._folder is None or self._current is None:
            return None
        return self._folder / self._current.path

    def set_custom_data(self, key: str, value: str) -> None:
        """A metadata.yaml ``custom_data`` entry (strings only, as rosbag2 requires)."""
        self._custom[str(key)] = str(value)

    # -- files --------------------------------------------------------------------------------

    def begin_file(self, label: str = "") -> Path:
        """Open ``<folder>/<folder name>_<index>.mcap``; ``label`` (e.g. "train 12") is stored."""
        folder = self._require_folder()
        if self._mcap is not None:
            raise BagError("a file is already open: call end_file() first")
        path = folder / f"{folder.name}_{self._next_index}.mcap"
        self._next_index += 1
        self._sink = _Sink(path)
        self._current = _FileStats(path.name, label)  # before the first write: a failed one names this file
        self._mcap = McapWriter(
            self._sink,  # type: ignore[arg-type]  # duck-typed stream
            chunk_size=self.config.chunk_size,
            compression=_COMPRESSION[self.config.compression],
        )
        self._mcap.start(profile=PROFILE, library="sar_agent.bag")
        self._mcap.add_metadata(SAR_RECORD, {"label": label, "file": path.name})
        self._channels = {}
        for entry in self._topics.values():
            self._register(entry)
        self._last_flush = time.monotonic()
        return path

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialized (CDR, with encapsulation header) message to the open file."""
        if self._mcap is None or self._current is None:
            raise BagError("no file open: call begin_file() first")
        name = absolute_topic(topic)
        channel = self._channels.get(name)
        if channel is None:
            raise BagError(f"unknown topic {name}: call add_topic() first")
        sequence = self._sequence.get(name, 0)
        self._sequence[name] = sequence + 1
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._mcap.add_message(channel, int(log_time_ns), bytes(data), int(publish), sequence)
        self._current.add(name, int(log_time_ns))
        self._topics[name].count += 1
        self._maybe_flush()

    def flush(self) -> None:
        """Close the open chunk now, so everything written so far survives a crash."""
        if self._mcap is not None:
            self._mcap.flush()
            self._last_flush = time.monotonic()

    def end_file(self) -> Path | None:
        """Finish and close the open file, then rewrite metadata.yaml atomically."""
        if self._mcap is None or self._sink is None or self._current is None:
            return None
        folder = self._require_folder()
        self._mcap.finish()
        self._sink.close(self.config.fsync)
        self._files.append(self._current)
        for name, count in self._current.topics.items():
            self._finished[name] = self._finished.get(name, 0) + count
        path = folder / self._current.path
        self._mcap, self._sink, self._current = None, None, None
        self._write_metadata()
        return path

    # -- internals ----------------------------------------------------------------------------

    def _require_folder(self) -> Path:
        if self._folder is None:
            raise BagError("writer not open: call open(folder) first")
        return self._folder

    def _register(self, entry: _Topic) -> None:
        assert self._mcap is not None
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

    def _maybe_flush(self) -> None:
        interval = self.config.flush_interval_s
        if interval is not None and time.monotonic() - self._last_flush >= interval:
            self.flush()

    def _metadata(self) -> dict[str, Any]:
        files = self._files
        starts = [f.start_ns for f in files if f.start_ns is not None]
        ends = [f.end_ns for f in files if f.end_ns is not None]
        start = min(starts) if starts else 0
        info: dict[str, Any] = {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f.count for f in files),
            "topics_with_message_count": [self._topic_info(t) for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in files],
            "files": [f.info() for f in files],
            "custom_data": self._custom_data() or None,
            "ros_distro": self.config.ros_distro,
        }
        return {METADATA_KEY: info}

    def _custom_data(self) -> dict[str, str]:
        data = dict(self._custom)
        labels = {f.path: f.label for f in self._files if f.label}
        if labels:
            data[LABELS_KEY] = json.dumps(labels, sort_keys=True)
        return data

    def _topic_info(self, topic: _Topic) -> dict[str, Any]:
        # Counts in metadata.yaml cover finished files only (what a reader will find listed).
        count = self._finished.get(topic.name, 0)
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

    def _write_metadata(self) -> None:
        folder = self._require_folder()
        text = _dump_yaml(self._metadata())
        write_text_atomically(folder / METADATA_FILE, text, self.config.fsync)

    def _load_existing(self, folder: Path) -> None:
        meta_path = folder / METADATA_FILE
        if meta_path.is_file():
            self._load_metadata(meta_path)
        listed = {f.path for f in self._files}
        for path in folder.glob("*.mcap"):
            if path.name not in listed:
                path.unlink()
        indices = [file_index(p) for p in folder.glob("*.mcap")]
        self._next_index = max([i + 1 for i in indices] + [len(self._files)])

    def _load_metadata(self, path: Path) -> None:
        try:
            info = yaml.safe_load(path.read_text("utf-8"))[METADATA_KEY]
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"cannot append to {path.parent}: bad {METADATA_FILE} ({exc})") from exc
        for item in info.get("topics_with_message_count") or []:
            meta = item["topic_metadata"]
            qos = tuple(parse_qos_profiles(meta.get("offered_qos_profiles"))) or (QosSpec(),)
            name = absolute_topic(meta["name"])
            self._topics[name] = _Topic(
                name, meta["type"], qos, meta.get("type_description_hash") or "",
                int(item.get("message_count") or 0),
            )
            self._finished[name] = self._topics[name].count
        for item in info.get("files") or []:
            start = int(item["starting_time"]["nanoseconds_since_epoch"])
            stats = _FileStats(item["path"], "", int(item["message_count"]), start,
                               start + int(item["duration"]["nanoseconds"]))
            self._files.append(stats)
        custom = dict(info.get("custom_data") or {})
        labels = json.loads(custom.pop(LABELS_KEY, "{}"))
        self._custom.update({str(k): str(v) for k, v in custom.items()})
        for stats in self._files:
            stats.label = str(labels.get(stats.path, ""))

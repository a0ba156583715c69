"""rosbag2-compatible MCAP bag writer (pure Python: takes already-serialized CDR bytes).

A bag is a folder holding ``<name>_<i>.mcap`` files plus ``metadata.yaml``, exactly as
``ros2 bag record -s mcap`` writes it on Jazzy, so ``ros2 bag info/play``, Foxglove and the
rosbags library read it. Every finished file is listed in metadata.yaml, which is rewritten
atomically after each file: a crash (even SIGKILL) leaves every earlier file complete and
listed, and the open file partial but readable up to its last completed chunk.

Design notes
- ``BagWriter`` (here) rotates files, one per episode, and keeps the folder crash safe: a file
  is listed only once finished, and one that will be recorded again is taken back.
- ``metadata.BagMetadata`` holds what metadata.yaml lists; ``mcap_file.McapFile`` writes one
  MCAP file (schemas, channels, messages, chunk flushes); ``qos_profiles.QosSpec`` is the
  offered QoS; ``msg_defs`` gives schema texts and type hashes.
- ``RecordPolicy`` (``record_policy``) decides what a recorder keeps; its default keeps a
  400-episode run small.

The names callers import from here (``QosSpec``, ``RecordPolicy``, ``WriterConfig``, the QoS
YAML helpers) are re-exported from those modules.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType

from . import msg_defs
from .common import METADATA_FILE, BagError, absolute_topic, file_index
from .mcap_file import McapFile, WriterConfig, _Sink  # noqa: F401  (_Sink: where tests inject disk faults)
from .metadata import LABELS_KEY, BagMetadata, TopicEntry
from .qos_profiles import (
    INFINITE_DURATION,
    Durability,
    History,
    QosSpec,
    Reliability,
    parse_qos_profiles,
    qos_profiles_yaml,
)
from .record_policy import RecordMode, RecordPolicy

__all__ = [
    "INFINITE_DURATION", "LABELS_KEY", "BagWriter", "Durability", "History", "QosSpec", "RecordMode",
    "RecordPolicy", "Reliability", "WriterConfig", "parse_qos_profiles", "qos_profiles_yaml",
]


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
        self._meta = BagMetadata(custom_data)
        self._folder: Path | None = None
        self._next_index = 0
        self._file: McapFile | None = None
        self._sequence: dict[str, int] = {}  # per topic, across the files of this writer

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
        if self._file is None:
            return
        path = self._require_folder() / self._file.stats.path
        self._meta.uncount(self._file.stats)
        file, self._file = self._file, None
        try:
            file.drop()
        finally:
            path.unlink(missing_ok=True)
            self._next_index -= 1  # the name is free again

    def remove_file(self, label: str) -> bool:
        """Take back the last finished file labelled ``label`` (an episode that will be recorded
        again): unlisted first (metadata.yaml rewritten), then deleted. False if there is none."""
        folder = self._require_folder()
        found = self._meta.take_back(label)
        if found is None:
            return False
        self._write_metadata()
        (folder / found.path).unlink(missing_ok=True)
        return True

    def remove_trailing(self, recorded_again: Callable[[str], bool]) -> list[str]:
        """Take back, from the last finished file backwards, every file whose label ``recorded_again``
        says will be recorded again, up to the first one it does not; returns their labels, last first.
        A run resumed from a checkpoint redoes the episodes after it: a process killed after an
        episode's file was finished but before its checkpoint was written leaves such files behind."""
        removed: list[str] = []
        while (label := self._meta.last_label()) and recorded_again(label):
            self.remove_file(label)
            removed.append(label)
        return removed

    def abandon(self) -> None:
        """After a failed write (a full disk): let go of the open file as it is, writing nothing more."""
        file, self._file, self._folder = self._file, None, None
        if file is not None:
            try:
                file.drop()
            except OSError:
                pass

    def close(self) -> None:
        """Finish the open file (if any) and write the final metadata.yaml."""
        if self._folder is None:
            return
        if self._file is not None:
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
        known = self._meta.topics.get(topic)
        if known is not None:
            if known.type_name != type_name:
                raise BagError(f"{topic} already has type {known.type_name}, not {type_name}")
            return topic
        msg_defs.message_definition(type_name)  # fail now, not at the next begin_file
        entry = TopicEntry(topic, type_name, profiles, msg_defs.type_hash(type_name) or "")
        self._meta.topics[topic] = entry
        if self._file is not None:
            self._file.register(entry)
        return topic

    @property
    def topics(self) -> dict[str, int]:
        """Message count per declared topic (finished and open files)."""
        return {name: t.count for name, t in self._meta.topics.items()}

    @property
    def folder(self) -> Path | None:
        return self._folder

    @property
    def file_open(self) -> bool:
        return self._file is not None

    @property
    def current_file(self) -> Path | None:
        """The file being written, if any."""
        if self._folder is None or self._file is None:
            return None
        return self._folder / self._file.stats.path

    def set_custom_data(self, key: str, value: str) -> None:
        """A metadata.yaml ``custom_data`` entry (strings only, as rosbag2 requires)."""
        self._meta.custom[str(key)] = str(value)

    # -- files --------------------------------------------------------------------------------

    def begin_file(self, label: str = "") -> Path:
        """Open ``<folder>/<folder name>_<index>.mcap``; ``label`` (e.g. "train 12") is stored."""
        folder = self._require_folder()
        if self._file is not None:
            raise BagError("a file is already open: call end_file() first")
        path = folder / f"{folder.name}_{self._next_index}.mcap"
        self._next_index += 1
        self._file = McapFile(path, label, self.config)  # held before its first write, which may fail
        self._file.start(self._meta.topics.values())
        return path

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialized (CDR, with encapsulation header) message to the open file."""
        if self._file is None:
            raise BagError("no file open: call begin_file() first")
        name = absolute_topic(topic)
        if not self._file.has_channel(name):
            raise BagError(f"unknown topic {name}: call add_topic() first")
        sequence = self._sequence.get(name, 0)
        self._sequence[name] = sequence + 1
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._file.write(name, data, log_time_ns, publish, sequence)
        self._meta.topics[name].count += 1
        self._file.maybe_flush()

    def flush(self) -> None:
        """Close the open chunk now, so everything written so far survives a crash."""
        if self._file is not None:
            self._file.flush()

    def end_file(self) -> Path | None:
        """Finish and close the open file, then rewrite metadata.yaml atomically."""
        if self._file is None:
            return None
        folder = self._require_folder()
        self._file.finish()
        stats = self._file.stats
        self._meta.add_finished(stats)
        self._file = None
        self._write_metadata()
        return folder / stats.path

    # -- internals ----------------------------------------------------------------------------

    def _require_folder(self) -> Path:
        if self._folder is None:
            raise BagError("writer not open: call open(folder) first")
        return self._folder

    def _write_metadata(self) -> None:
        self._meta.write(self._require_folder(), self.config.ros_distro, self.config.fsync)

    def _load_existing(self, folder: Path) -> None:
        meta_path = folder / METADATA_FILE
        if meta_path.is_file():
            self._meta.load(meta_path)
        listed = {f.path for f in self._meta.files}
        for path in folder.glob("*.mcap"):
            if path.name not in listed:
                path.unlink()
        indices = [file_index(p) for p in folder.glob("*.mcap")]
        self._next_index = max([i + 1 for i in indices] + [len(self._meta.files)])

"""Read rosbag2 MCAP bags, including the partial file a crash leaves (pure Python, no rclpy).

``read_messages(path)`` takes a bag folder (the files metadata.yaml lists, in order, then any
``.mcap`` in the folder that it does not list yet, such as the file that was open when the
recorder died) or a single ``.mcap`` file. Files are streamed front to back (the MCAP
non-seeking path), so a file without a summary or footer yields every message up to its last
complete chunk; what could not be read is recorded in a :class:`ReadReport`.

Messages are decoded lazily (``BagMessage.decode()``) with mcap_ros2's pure-Python decoder
factory from the ``ros2msg`` schema stored in the file.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable, Collection, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from .common import (
    HASH_KEY,
    MCAP_MAGIC,
    METADATA_FILE,
    METADATA_KEY,
    QOS_KEY,
    SAR_RECORD,
    BagError,
    absolute_topic,
    file_index,
    topic_matches,
)
from .writer import QosSpec, parse_qos_profiles

# What a cut or torn file raises while being parsed (EndOfFile is an McapError).
_STREAM_ERRORS = (McapError, struct.error, ValueError, EOFError, MemoryError)
_CHUNK_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError, KeyError)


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


@dataclass
class FileReport:
    """What reading one file gave."""

    path: str
    listed: bool  # in metadata.yaml (False: the file a crash left, or a lone .mcap)
    label: str = ""
    messages: int = 0  # messages read (before topic filtering; chunks a time window skips
    # are not read, so not counted)
    complete: bool = False
    skipped_chunks: int = 0
    reason: str = ""  # why it is not complete ("" when complete)


@dataclass
class ReadReport:
    """Files read, files partial, messages recovered, and why anything was skipped."""

    path: str
    files: list[FileReport] = field(default_factory=list)

    @property
    def files_read(self) -> list[str]:
        return [f.path for f in self.files]

    @property
    def files_partial(self) -> list[FileReport]:
        return [f for f in self.files if not f.complete]

    @property
    def messages_recovered(self) -> int:
        return sum(f.messages for f in self.files)

    @property
    def partial(self) -> bool:
        return bool(self.files_partial)

    def skipped_line(self) -> str:
        """One line saying what was skipped ("" when every file was complete)."""
        parts = [f"{Path(f.path).name}: {f.reason}" for f in self.files_partial]
        if not parts:
            return ""
        return (f"skipped: {len(parts)} of {len(self.files)} file(s) partial "
                f"({'; '.join(parts)}); {self.messages_recovered} messages recovered")

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "files_read": len(self.files),
            "files_partial": [
                {"path": f.path, "messages": f.messages, "reason": f.reason}
                for f in self.files_partial
            ],
            "messages_recovered": self.messages_recovered,
        }


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag, from metadata.yaml or the channel records."""

    name: str
    type_name: str
    qos: tuple[QosSpec, ...]
    type_hash: str
    message_count: int | None  # None when only known from a file metadata.yaml does not list


@dataclass(frozen=True)
class _BagFile:
    path: Path
    listed: bool
    start_ns: int | None = None  # from metadata.yaml, to skip files outside a time window
    end_ns: int | None = None
    count: int | None = None


@functools.lru_cache(maxsize=64)
def _decoder(type_name: str, encoding: str, text: str) -> Callable[[bytes], Any]:
    # One decoder per distinct schema text: DecoderFactory caches by schema id, which repeats
    # across files, so each distinct text gets its own factory and a synthetic id.
    schema = Schema(id=1, name=type_name, encoding=encoding, data=text.encode("utf-8"))
    decoder = DecoderFactory().decoder_for("cdr", schema)
    if decoder is None:
        raise BagError(f"cannot decode {type_name}: schema encoding {encoding!r} is not ros2msg")
    return decoder


# -- locating files ---------------------------------------------------------------------------


def read_metadata(folder: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a bag folder (None if it has none)."""
    path = folder / METADATA_FILE
    if not path.is_file():
        return None
    try:
        info = yaml.safe_load(path.read_text("utf-8"))[METADATA_KEY]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"{path}: not a rosbag2 metadata file ({exc.__class__.__name__})") from exc
    if not isinstance(info, dict):
        raise BagError(f"{path}: not a rosbag2 metadata file")
    return info


def _listed_files(folder: Path, info: Mapping[str, Any]) -> list[_BagFile]:
    timing = {str(f.get("path")): f for f in info.get("files") or [] if isinstance(f, dict)}
    names = list(info.get("relative_file_paths") or timing.keys())
    out: list[_BagFile] = []
    for name in names:
        entry = timing.get(str(name))
        if entry is None:
            out.append(_BagFile(folder / name, True))
            continue
        try:
            start = int(entry["starting_time"]["nanoseconds_since_epoch"])
            end = start + int(entry["duration"]["nanoseconds"])
            count = int(entry["message_count"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f"{folder / METADATA_FILE}: bad files entry for {name}") from exc
        out.append(_BagFile(folder / name, True, start, end, count))
    return out


def bag_files(path: str | Path) -> list[_BagFile]:
    """The files of a bag in reading order (raises BagError if ``path`` is not a bag)."""
    root = Path(path)
    if root.is_file():
        return [_BagFile(root, False)]
    if not root.is_dir():
        raise BagError(f"{root}: no such bag (not a folder or .mcap file)")
    info = read_metadata(root)
    listed = _listed_files(root, info) if info is not None else []
    known = {f.path.name for f in listed}
    extra = sorted((p for p in root.glob("*.mcap") if p.name not in known),
                   key=lambda p: (file_index(p), p.name))
    if info is None and not extra:
        raise BagError(f"{root}: not a bag (no {METADATA_FILE} and no .mcap files)")
    files = listed + [_BagFile(p, False) for p in extra]
    if all(file_index(f.path) >= 0 for f in files):
        # <bag>_<i>.mcap: index order is recording order, also for a file a crash left
        # before an appended run added higher-numbered ones (sort is stable otherwise).
        files.sort(key=lambda f: file_index(f.path))
    return files


# -- reading one file -------------------------------------------------------------------------


@dataclass
class _FileState:
    """Schemas and channels seen so far in one file, and the filters."""

    name: str
    topics: Collection[str] | None
    start_ns: int | None
    end_ns: int | None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, ChannelInfo | None] = field(default_factory=dict)  # None: filtered out
    may_skip: bool = False  # every channel is known up front, so chunks may go unread
    filtered_chunks: int = 0  # chunks left unread because they are outside the time window
    orphans: int = 0  # messages whose channel record was never seen (lost with a chunk)
    chunk_error: str = ""  # the first corrupt chunk's error
    truncation: str = ""  # why the file stopped early

    def add_channel(self, record: Channel) -> None:
        schema = self.schemas.get(record.schema_id)
        info = ChannelInfo(
            topic=record.topic,
            type_name=schema.name if schema else "",
            message_encoding=record.message_encoding,
            schema_encoding=schema.encoding if schema else "",
            schema_text=schema.data.decode("utf-8", "replace") if schema else "",
            offered_qos_profiles=record.metadata.get(QOS_KEY, ""),
            type_hash=record.metadata.get(HASH_KEY, ""),
        )
        wanted = self.topics is None or any(topic_matches(info.topic, t) for t in self.topics)
        self.channels[record.id] = info if wanted else None

    def in_window(self, start: int, end: int) -> bool:
        return ((self.start_ns is None or end >= self.start_ns)
                and (self.end_ns is None or start < self.end_ns))


def _check_magic(handle: IO[bytes], path: Path) -> bool:
    """True if the file starts with the MCAP magic; False if it is cut before the end of it."""
    head = handle.read(len(MCAP_MAGIC))
    handle.seek(0)
    if head == MCAP_MAGIC:
        return True
    if MCAP_MAGIC.startswith(head):
        return False  # empty or cut inside the magic: a file the crash left at its birth
    raise BagError(f"{path}: not an MCAP file (bad magic bytes)")


def _records(state: _FileState, report: FileReport, record: Any) -> Iterator[BagMessage]:
    """Handle one top-level or chunk-inner record, yielding the messages it holds."""
    if isinstance(record, Schema):
        state.schemas[record.id] = record
    elif isinstance(record, Channel):
        state.add_channel(record)
    elif isinstance(record, Message):
        report.messages += 1
        if record.channel_id not in state.channels:
            state.orphans += 1
            return
        info = state.channels[record.channel_id]
        if info is not None and state.in_window(record.log_time, record.log_time):
            yield BagMessage(info.topic, info.type_name, record.log_time, record.publish_time,
                             record.data, state.name, info)
    elif isinstance(record, Metadata) and record.name == SAR_RECORD:
        report.label = record.metadata.get("label", "")


def _chunk(state: _FileState, report: FileReport, chunk: Chunk) -> Iterator[BagMessage]:
    """Messages of a chunk; a torn chunk (bad CRC, bad zstd) is counted and skipped."""
    if state.may_skip and not state.in_window(chunk.message_start_time, chunk.message_end_time):
        # Outside the time window: skip without decompressing. Only done when the summary gave
        # every channel, because a chunk may hold the only copy of a channel record.
        state.filtered_chunks += 1
        return
    try:
        inner = breakup_chunk(chunk, validate_crc=True)
    except _CHUNK_ERRORS as exc:
        report.skipped_chunks += 1
        state.chunk_error = state.chunk_error or f"{type(exc).__name__}: {exc}"
        return
    for record in inner:
        yield from _records(state, report, record)


def _read_file(bag_file: _BagFile, state: _FileState, report: FileReport) -> Iterator[BagMessage]:
    try:
        handle = open(bag_file.path, "rb")
    except OSError as exc:
        raise BagError(f"{bag_file.path}: cannot read ({exc.strerror or exc})") from exc
    with handle:
        if not _check_magic(handle, bag_file.path):
            state.truncation = "file ends before the MCAP header (crash at creation)"
        else:
            yield from _stream_file(handle, bag_file, state, report)
    report.reason = _reason(state, report)
    report.complete = report.complete and not report.reason


def _stream_file(handle: IO[bytes], bag_file: _BagFile, state: _FileState,
                 report: FileReport) -> Iterator[BagMessage]:
    if state.start_ns is not None or state.end_ns is not None:
        _preload_channels(handle, state)
    # A record cannot be larger than the file: a torn length field fails fast.
    size = bag_file.path.stat().st_size
    records = StreamReader(handle, emit_chunks=True, record_size_limit=size).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except _STREAM_ERRORS as exc:
            state.truncation = _truncation_reason(report, exc)
            return
        if isinstance(record, Chunk):
            yield from _chunk(state, report, record)
        elif isinstance(record, Footer):
            report.complete = True
        else:
            yield from _records(state, report, record)
    if not report.complete:
        state.truncation = "no footer"


def _reason(state: _FileState, report: FileReport) -> str:
    parts = []
    if report.skipped_chunks:
        parts.append(f"{report.skipped_chunks} corrupt chunk(s) skipped ({state.chunk_error})")
    if state.orphans:
        parts.append(f"{state.orphans} messages of unknown channels skipped")
    if state.truncation:
        parts.append(state.truncation)
    return "; ".join(parts)


def _preload_channels(handle: IO[bytes], state: _FileState) -> None:
    """Schemas and channels from the summary section of a finished file (if it has one)."""
    try:
        summary = SeekingReader(handle).get_summary()
    except Exception:  # noqa: BLE001 - only an optimisation: any failure means "stream it all"
        summary = None
    handle.seek(0)
    if summary is None:
        return
    state.schemas.update(summary.schemas)
    for channel in summary.channels.values():
        state.add_channel(channel)
    state.may_skip = True


def _truncation_reason(report: FileReport, exc: BaseException) -> str:
    if report.complete:
        report.complete = False
        return "ends after its footer but without the closing magic"
    if isinstance(exc, (EndOfFile, struct.error)):
        what = "truncated, no footer (the recorder died or the file was cut)"
    else:
        what = f"unreadable record ({type(exc).__name__}: {exc})"
    return f"{what}; kept {report.messages} messages up to the last complete chunk"


# -- public API -------------------------------------------------------------------------------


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
        state = _FileState(bag_file.path.name, topics, start_ns, end_ns)
        yield from _read_file(bag_file, state, file_report)
        seen += file_report.messages + state.filtered_chunks  # a chunk holds >= 1 message
    if seen == 0:
        raise BagError(f"{path}: empty bag (no messages)")


def _outside(bag_file: _BagFile, start_ns: int | None, end_ns: int | None) -> bool:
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


def _scan_channels(bag_file: _BagFile) -> list[ChannelInfo]:
    state = _FileState(bag_file.path.name, None, None, None)
    for _ in _read_file(bag_file, state, FileReport(str(bag_file.path), bag_file.listed)):
        pass
    return [c for c in state.channels.values() if c is not None]

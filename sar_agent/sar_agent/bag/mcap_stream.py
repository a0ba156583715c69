"""Stream one MCAP file front to back, recovering what a crash left (pure Python, no rclpy).

Files are streamed (the MCAP non-seeking path), so a file without a summary or footer yields
every message up to its last complete chunk; a torn chunk is counted and skipped, and what
could not be read is recorded in the file's :class:`FileReport`.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .bag_files import BagFile
from .common import HASH_KEY, MCAP_MAGIC, QOS_KEY, SAR_RECORD, BagError, topic_matches
from .messages import BagMessage, ChannelInfo
from .read_report import FileReport

# What a cut or torn file raises while being parsed (EndOfFile is an McapError).
_STREAM_ERRORS = (McapError, struct.error, ValueError, EOFError, MemoryError)
_CHUNK_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError, KeyError)


@dataclass
class FileState:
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


def _records(state: FileState, report: FileReport, record: Any) -> Iterator[BagMessage]:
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


def _chunk(state: FileState, report: FileReport, chunk: Chunk) -> Iterator[BagMessage]:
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


def read_file(bag_file: BagFile, state: FileState, report: FileReport) -> Iterator[BagMessage]:
    """The messages of one file that pass ``state``'s filters; ``report`` says what was read."""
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


def _stream_file(handle: IO[bytes], bag_file: BagFile, state: FileState,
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


def _reason(state: FileState, report: FileReport) -> str:
    parts = []
    if report.skipped_chunks:
        parts.append(f"{report.skipped_chunks} corrupt chunk(s) skipped ({state.chunk_error})")
    if state.orphans:
        parts.append(f"{state.orphans} messages of unknown channels skipped")
    if state.truncation:
        parts.append(state.truncation)
    return "; ".join(parts)


def _preload_channels(handle: IO[bytes], state: FileState) -> None:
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

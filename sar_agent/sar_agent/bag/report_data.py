"""The report's first pass over a bag: episodes, arenas and message times (pure Python, no rclpy).

Episodes are rebuilt from the agent/episode records (one per finished episode, published at
its end); each episode owns the messages logged from its arena_markers message (published at
its start; else from the previous record) up to its own record, which is how odometry and
camera frames are assigned to it. Only agent/episode and arena_markers are decoded in this
pass; the other topics are only timed.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sar_msgs_py import names
from sar_sim.arena import PAPER_LAYOUT

from .common import BagError, topic_matches
from .reader import BagMessage, ReadReport, bag_topics, read_messages

# Camera and pose topics are found by type, so a robot's own names (/camera/image_color) are read too.
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
ODOM_TYPES = ("nav_msgs/msg/Odometry",)
_CUBE, _SPHERE, _CYLINDER = 1, 2, 3
_DELETE, _DELETEALL = 2, 3


@dataclass
class Episode:
    """One agent/episode record plus what the bag holds for its time range."""

    mode: str
    part: int | None
    episode: int | None
    steps: int | None
    success: bool
    epsilon: float | None
    ret: float | None
    loss: float | None
    arena_seed: int | None
    arena_index: int | None
    stamp_ns: int  # header.stamp (sim time)
    end_ns: int  # log time of the record
    start_ns: int  # log time after which the episode's messages start (exclusive)
    ordinal: int = 0  # position among episodes of the same mode
    odom_count: int = 0
    image_count: int = 0
    step_count: int = 0  # agent/step records in the range
    shift: str = ""  # the evaluation shift it ran under ('' = none)
    layout: str = PAPER_LAYOUT  # where its victim and robot were placed (bags before layouts: the paper's)

    def condition(self) -> str:
        """' swapped dim_light': the layout (unless the paper's) and the shift it ran under."""
        return "".join(f" {part}" for part in (self.layout if self.layout != PAPER_LAYOUT else "", self.shift) if part)

    def label(self) -> str:
        result = "success" if self.success else "failed"
        return f"{self.mode}{self.condition()} ep {self.episode} ({result}, {self.steps} steps)"


@dataclass(frozen=True)
class Shape:
    """An arena marker seen from above."""

    ns: str
    kind: str  # "box" | "circle"
    x: float
    y: float
    sx: float
    sy: float
    yaw: float


@dataclass
class RunData:
    """Everything the first pass keeps (small: times, records and arena snapshots)."""

    episodes: list[Episode] = field(default_factory=list)
    arenas: list[tuple[int, list[Shape]]] = field(default_factory=list)  # (log time, shapes)
    odom_times: list[int] = field(default_factory=list)
    image_times: list[int] = field(default_factory=list)
    step_times: list[int] = field(default_factory=list)
    bad_records: int = 0
    image_topics: tuple[str, ...] = ()
    odom_topics: tuple[str, ...] = ()


# -- pass 1: records, arenas, message times ---------------------------------------------------


def _values(msg: Any, status_name: str) -> dict[str, str] | None:
    for status in msg.status:
        if status.name == status_name:
            return {kv.key: kv.value for kv in status.values}
    return None


def _num(values: dict[str, str], key: str, kind: type) -> Any:
    try:
        return kind(float(values[key])) if kind is int else kind(values[key])
    except (KeyError, ValueError, TypeError, OverflowError):
        return None


def _episode(values: dict[str, str], msg: Any, log_time: int) -> Episode:
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return Episode(
        mode=values.get("mode", "?"), part=_num(values, "part", int),
        episode=_num(values, "episode", int), steps=_num(values, "steps", int),
        success=values.get("success", "0").strip().lower() in ("1", "true"),
        epsilon=_num(values, "epsilon", float), ret=_num(values, "return", float),
        loss=_num(values, "loss", float), arena_seed=_num(values, "arena_seed", int),
        arena_index=_num(values, "arena_index", int), stamp_ns=stamp, end_ns=log_time,
        start_ns=-1, shift=values.get("shift", ""), layout=values.get("layout", "") or PAPER_LAYOUT,
    )


def quaternion_yaw(q: Any) -> float:
    """The yaw (rotation about z) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _apply_markers(state: dict[tuple[str, int], Shape], msg: Any) -> None:
    for m in msg.markers:
        if m.action == _DELETEALL:
            state.clear()
        elif m.action == _DELETE:
            state.pop((m.ns, m.id), None)
        elif m.type in (_CUBE, _SPHERE, _CYLINDER):
            kind = "box" if m.type == _CUBE else "circle"
            p = m.pose.position
            state[(m.ns, m.id)] = Shape(m.ns, kind, float(p.x), float(p.y), float(m.scale.x),
                                        float(m.scale.y), quaternion_yaw(m.pose.orientation))


def _topics_of_type(path: str | Path, types: tuple[str, ...], default: str) -> tuple[str, ...]:
    """The bag's topics of one of ``types`` (a robot's own names), else those named ``default``."""
    try:
        topics = bag_topics(path)
    except BagError:
        topics = {}
    by_type = tuple(name for name, info in topics.items() if info.type_name in types)
    return by_type or tuple(name for name in topics if topic_matches(name, default)) or (default,)


def collect(path: str | Path, report: ReadReport) -> RunData:
    """First pass over the whole bag: decode only agent/episode and arena_markers."""
    data = RunData(image_topics=_topics_of_type(path, IMAGE_TYPES, names.TOPIC_IMAGE),
                   odom_topics=_topics_of_type(path, ODOM_TYPES, names.TOPIC_ODOM))
    markers: dict[tuple[str, int], Shape] = {}
    for message in read_messages(path, report=report):
        _collect_one(data, markers, message)
    _assign_windows(data)
    return data


def _collect_one(data: RunData, markers: dict[tuple[str, int], Shape], m: BagMessage) -> None:
    if any(topic_matches(m.topic, t) for t in data.odom_topics):
        data.odom_times.append(m.log_time_ns)
    elif any(topic_matches(m.topic, t) for t in data.image_topics):
        data.image_times.append(m.log_time_ns)
    elif topic_matches(m.topic, names.TOPIC_AGENT_STEP):
        data.step_times.append(m.log_time_ns)
    elif topic_matches(m.topic, names.TOPIC_AGENT_EPISODE):
        _collect_episode(data, m)
    elif topic_matches(m.topic, names.TOPIC_ARENA_MARKERS):
        try:
            _apply_markers(markers, m.decode())
        except Exception:  # noqa: BLE001 - one torn marker message must not end the report
            data.bad_records += 1
            return
        data.arenas.append((m.log_time_ns, list(markers.values())))


def _collect_episode(data: RunData, m: BagMessage) -> None:
    try:
        msg = m.decode()
        values = _values(msg, names.EPISODE_STATUS_NAME)
    except Exception:  # noqa: BLE001 - count it, keep going
        values = None
    if values is None:
        data.bad_records += 1
        return
    data.episodes.append(_episode(values, msg, m.log_time_ns))


def _assign_windows(data: RunData) -> None:
    """Order episodes by log time and give each its time range.

    An episode starts at its arena_markers message (published at every episode start) or,
    without one, where the previous episode ended; so the messages of an episode whose
    agent/episode record was lost (a cut file) are not merged into the next one.
    """
    data.episodes.sort(key=lambda e: e.end_ns)
    for times in (data.odom_times, data.image_times, data.step_times):
        times.sort()
    arena_times = sorted(t for t, _ in data.arenas)
    previous = -1
    ordinals: dict[str, int] = {}
    for ep in data.episodes:
        starts = arena_times[bisect.bisect_right(arena_times, previous):
                             bisect.bisect_right(arena_times, ep.end_ns)]
        ep.start_ns = starts[-1] - 1 if starts else previous
        ep.ordinal = ordinals.get(ep.mode, 0)
        ordinals[ep.mode] = ep.ordinal + 1
        ep.odom_count = _count_in(data.odom_times, ep.start_ns, ep.end_ns)
        ep.image_count = _count_in(data.image_times, ep.start_ns, ep.end_ns)
        ep.step_count = _count_in(data.step_times, ep.start_ns, ep.end_ns)
        previous = ep.end_ns


def _count_in(times: Sequence[int], start: int, end: int) -> int:
    """Times in (start, end]."""
    return bisect.bisect_right(times, end) - bisect.bisect_right(times, start)

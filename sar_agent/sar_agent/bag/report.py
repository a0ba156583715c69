"""``bag_report``: the paper's tables and figures from a recorded sar run (no rclpy).

Episodes are rebuilt from the agent/episode records (one per finished episode, published at
its end); each episode owns the messages logged from its arena_markers message (published at
its start; else from the previous record) up to its own record, which is how odometry and
camera frames are assigned to it. Only agent/episode and arena_markers are decoded in the
first pass; odometry and frames are decoded for the few episodes drawn, by time window.
Output (``--out``, default ``<bag>/report/``):

- Table 1 (training, per part of ``--episodes-per-part``): episodes, success rate, minimum
  steps among successes; Table 2 (evaluation, and random-policy episodes as their own row):
  average steps (all episodes), success rate, minimum steps among successes.
- finishing_steps.png (Fig. 6/7), epsilon.png (Fig. 4), trajectories.png (Fig. 2: bird's-eye
  odometry over the arena drawn from arena_markers), camera_strip.png (Fig. 5).
- paths.png: every evaluation episode's path over its own arena, successes apart from failures;
  episode.gif: the shortest successful episode with frames, the camera beside the top view.
- summary.json (per-episode rows and both tables) and report.md (tables + figures).

Exit codes: 0 done (a partial bag too, with one line saying what was skipped); 2 not a bag,
empty bag or a file that is not MCAP; 1 output folder not writable.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: the report runs on CI and over ssh
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from sar_agent.tables import markdown, table1, table1_cells, table2, table2_cells, text  # noqa: E402
from sar_msgs_py import names  # noqa: E402
from sar_msgs_py.images import ImageDecodeError, decode, decode_compressed  # noqa: E402
from sar_sim.arena import PAPER_LAYOUT  # noqa: E402

from .common import BagError, topic_matches  # noqa: E402
from .reader import BagMessage, ReadReport, bag_topics, read_messages  # noqa: E402

# Camera and pose topics are found by type, so a robot's own names (/camera/image_color) are read too.
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
ODOM_TYPES = ("nav_msgs/msg/Odometry",)

FIGURES = ("finishing_steps", "epsilon", "trajectories", "camera_strip", "paths", "episode")
_CUBE, _SPHERE, _CYLINDER = 1, 2, 3
_DELETE, _DELETEALL = 2, 3


@dataclass(frozen=True)
class ReportConfig:
    episodes_per_part: int = 50
    max_steps: int | None = None  # None: the largest step count seen
    trajectories: int = 4  # panels in trajectories.png
    strip_frames: int = 8  # frames in camera_strip.png
    animate: bool = True  # episode.gif (one frame per step: a few seconds of matplotlib per episode)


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


def _yaw(q: Any) -> float:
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
                                        float(m.scale.y), _yaw(m.pose.orientation))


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


# -- tables -----------------------------------------------------------------------------------


def finishing_step(ep: Episode, max_steps: int) -> int:
    """Paper Fig. 6/7: the step the victim was reached at, max_steps when it was not."""
    return int(ep.steps) if ep.success and ep.steps is not None else max_steps


def table_lines(rows1: Sequence[dict[str, Any]], rows2: Sequence[dict[str, Any]],
                per_part: int, as_markdown: bool) -> list[str]:
    render = markdown if as_markdown else text
    title1 = f"Table 1. Training, per part of {per_part} episodes"
    title2 = "Table 2. Evaluation (average over all episodes; min over successes)"
    lines = [("### " if as_markdown else "") + title1, *render(*table1_cells(rows1)), ""]
    lines += [("### " if as_markdown else "") + title2, *render(*table2_cells(rows2))]
    return lines


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def plot_finishing_steps(episodes: Sequence[Episode], max_steps: int, per_part: int,
                         out: Path) -> str | None:
    train = [e for e in episodes if e.mode == "train"]
    if not train:
        return None
    x = np.array([(e.episode if e.episode is not None else e.ordinal) + 1 for e in train])
    y = np.array([finishing_step(e, max_steps) for e in train])
    ok = np.array([e.success for e in train])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(x, y, color="0.75", linewidth=0.8, zorder=1)
    ax.scatter(x[ok], y[ok], s=10, color="tab:green", label="victim reached", zorder=2)
    ax.scatter(x[~ok], y[~ok], s=10, color="tab:red", marker="x", label="failed (max steps)",
               zorder=2)
    for boundary in range(per_part, int(x.max()), per_part):
        ax.axvline(boundary + 0.5, color="0.85", linewidth=0.8, zorder=0)
    ax.set(xlabel="training episode", ylabel="finishing step", ylim=(0, max_steps * 1.05),
           title="Finishing step per training episode")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "finishing_steps.png")


def plot_epsilon(episodes: Sequence[Episode], out: Path) -> str | None:
    train = [e for e in episodes if e.mode == "train" and e.epsilon is not None]
    if not train:
        return None
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot([(e.episode if e.episode is not None else e.ordinal) + 1 for e in train],
            [e.epsilon for e in train], color="tab:blue")
    ax.set(xlabel="training episode", ylabel="epsilon", ylim=(0, 1.05),
           title="Exploration rate per episode")
    return _save(fig, out / "epsilon.png")


def _arena_at(arenas: Sequence[tuple[int, list[Shape]]], end_ns: int) -> list[Shape]:
    times = [t for t, _ in arenas]
    index = bisect.bisect_right(times, end_ns) - 1
    return arenas[index][1] if index >= 0 else []


def _draw_arena(ax: Any, shapes: Iterable[Shape]) -> None:
    colors = {"walls": "0.3", "obstacles": "tab:brown", "victim": "tab:red"}
    for s in shapes:
        color = colors.get(s.ns, "0.5")
        if s.kind == "circle":
            ax.add_patch(Circle((s.x, s.y), max(s.sx, 0.01) / 2, color=color, zorder=2))
            continue
        rect = Rectangle((s.x - s.sx / 2, s.y - s.sy / 2), s.sx, s.sy, color=color, zorder=2)
        rect.set_transform(Affine2D().rotate_around(s.x, s.y, s.yaw) + ax.transData)
        ax.add_patch(rect)


def _odom_xy(path: str | Path, topics: Sequence[str], start: int, end: int) -> np.ndarray:
    points = []
    for m in read_messages(path, topics=list(topics), start_ns=start + 1, end_ns=end + 1):
        p = m.decode().pose.pose.position
        points.append((float(p.x), float(p.y)))
    return np.array(points, dtype=float).reshape(-1, 2)


def pick_trajectories(episodes: Sequence[Episode], count: int) -> list[Episode]:
    """First and last training episode, the shortest success, then evaluation episodes."""
    with_odom = [e for e in episodes if e.odom_count >= 2]
    train = [e for e in with_odom if e.mode == "train"]
    wins = sorted((e for e in train if e.success), key=lambda e: e.steps or 0)
    others = [e for e in with_odom if e.mode != "train"]
    picks: list[Episode] = []
    for ep in [*train[:1], *wins[:1], *train[-1:], *others[:1], *others[1:], *train]:
        if ep not in picks and len(picks) < count:
            picks.append(ep)
    return sorted(picks, key=lambda e: e.end_ns)


def plot_trajectories(path: str | Path, data: RunData, count: int, out: Path) -> str | None:
    picks = pick_trajectories(data.episodes, count)
    windows = [(e.start_ns, e.end_ns, e.label()) for e in picks]
    if not windows and len(data.odom_times) >= 2:
        windows = [(-1, data.odom_times[-1], "all recorded odometry (no episode records)")]
    if not windows:
        return None
    fig, axes = plt.subplots(1, len(windows), figsize=(3.6 * len(windows), 3.8), squeeze=False)
    for ax, (start, end, title) in zip(axes[0], windows):
        _draw_arena(ax, _arena_at(data.arenas, end))
        xy = _odom_xy(path, data.odom_topics, start, end)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", linewidth=1.2, zorder=3)
        ax.plot(*xy[0], "o", color="tab:green", markersize=5, zorder=4)
        ax.plot(*xy[-1], "s", color="tab:blue", markersize=4, zorder=4)
        ax.set(xlim=(-1.1, 1.1), ylim=(-1.1, 1.1), aspect="equal", title=title,
               xlabel="x [m]", ylabel="y [m]")
        ax.title.set_fontsize(8)
    return _save(fig, out / "trajectories.png")


def _odom_poses(path: str | Path, topics: Sequence[str], start: int, end: int) -> list[tuple[int, float, float,
                                                                                           float]]:
    """(log time, x, y, yaw) of each odometry message in (start, end]."""
    poses = []
    for m in read_messages(path, topics=list(topics), start_ns=start + 1, end_ns=end + 1):
        pose = m.decode().pose.pose
        poses.append((m.log_time_ns, float(pose.position.x), float(pose.position.y), _yaw(pose.orientation)))
    return poses


def plot_paths(path: str | Path, data: RunData, out: Path, panels: int = 10) -> str | None:
    """paths.png: each evaluation episode's path over its own arena, successes first, then failures."""
    evaluations = [e for e in data.episodes if e.mode not in ("train", "validate") and e.odom_count >= 2]
    picks = ([e for e in evaluations if e.success] + [e for e in evaluations if not e.success])[:panels]
    if not picks:
        return None
    columns = min(5, len(picks))
    rows = -(-len(picks) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 2.75 * rows), squeeze=False)
    for ax in axes.flat[len(picks):]:
        ax.set_axis_off()
    for ax, ep in zip(axes.flat, picks):
        _draw_arena(ax, _arena_at(data.arenas, ep.end_ns))
        xy = _odom_xy(path, data.odom_topics, ep.start_ns, ep.end_ns)
        color = "tab:green" if ep.success else "tab:red"
        ax.plot(xy[:, 0], xy[:, 1], color=color, linewidth=1.4, zorder=3)
        ax.plot(*xy[0], "o", color="black", markersize=3, zorder=4)
        ax.set(xlim=(-1.05, 1.05), ylim=(-1.05, 1.05), aspect="equal", xticks=[], yticks=[])
        condition = ep.condition().strip().replace(" ", ", ")
        ax.set_title(f"{'reached' if ep.success else 'failed'} in {ep.steps} steps" + (f", {condition}" if condition
                     else ""), fontsize=8, color=color)
    reached = sum(1 for e in evaluations if e.success)
    fig.suptitle(f"{reached} of {len(evaluations)} {picks[0].mode} episodes reached the victim (red disc); "
                 "paths from the start (black dot)", fontsize=9)
    return _save(fig, out / "paths.png")


def pick_animated_episode(episodes: Sequence[Episode]) -> Episode | None:
    """The shortest successful evaluation episode with camera frames (else any with frames)."""
    framed = [e for e in episodes if e.image_count >= 2 and e.odom_count >= 2]
    wins = sorted((e for e in framed if e.success and e.mode != "train"), key=lambda e: e.steps or 0)
    return (wins or sorted((e for e in framed if e.success), key=lambda e: e.steps or 0) or framed or [None])[0]


def animate_episode(path: str | Path, data: RunData, out: Path, fps: int = 6) -> str | None:
    """episode.gif: one episode as the robot saw it (camera) beside the arena from above."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    ep = pick_animated_episode(data.episodes)
    if ep is None:
        return None
    frames = [(m.log_time_ns, img) for m in read_messages(path, topics=list(data.image_topics),
                                                          start_ns=ep.start_ns + 1, end_ns=ep.end_ns + 1)
              if (img := _frame(m.decode())) is not None]
    poses = _odom_poses(path, data.odom_topics, ep.start_ns, ep.end_ns)
    if len(frames) < 2 or len(poses) < 2:
        return None
    times = [t for t, *_ in poses]
    fig, (camera, top) = plt.subplots(1, 2, figsize=(6.4, 3.0), gridspec_kw={"width_ratios": [1.3, 1]})
    shown = camera.imshow(frames[0][1], interpolation="nearest")
    camera.set_axis_off()
    _draw_arena(top, _arena_at(data.arenas, ep.end_ns))
    top.set(xlim=(-1.05, 1.05), ylim=(-1.05, 1.05), aspect="equal", xticks=[], yticks=[])
    trail, = top.plot([], [], color="tab:green", linewidth=1.3, zorder=3)
    robot, = top.plot([], [], "o", color="tab:blue", markersize=5, zorder=4)
    heading, = top.plot([], [], color="tab:blue", linewidth=1.5, zorder=4)
    title = fig.suptitle("", fontsize=9)

    def draw(index: int) -> tuple[Any, ...]:
        when, image = frames[index]
        seen = max(0, bisect.bisect_right(times, when) - 1)  # the newest pose at this frame
        _, x, y, yaw = poses[seen]
        shown.set_data(image)
        trail.set_data([p[1] for p in poses[:seen + 1]], [p[2] for p in poses[:seen + 1]])
        robot.set_data([x], [y])
        heading.set_data([x, x + 0.12 * math.cos(yaw)], [y, y + 0.12 * math.sin(yaw)])
        title.set_text(f"{ep.label()}: step {index} of {len(frames) - 1}")
        return shown, trail, robot, heading, title

    animation = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    target = out / "episode.gif"
    animation.save(target, writer=PillowWriter(fps=fps), dpi=100)
    plt.close(fig)
    return target.name


def _frame(msg: Any) -> np.ndarray | None:
    """An RGB uint8 array from a sensor_msgs/Image (any encoding the agent takes) or CompressedImage."""
    try:
        if hasattr(msg, "encoding"):
            return decode(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data)
        return decode_compressed(msg.data)
    except ImageDecodeError:
        return None


def pick_strip_episode(episodes: Sequence[Episode]) -> Episode | None:
    """An evaluation episode with frames if any, else the last training one with frames."""
    framed = [e for e in episodes if e.image_count > 0]
    evals = [e for e in framed if e.mode == "eval"]
    return (evals or framed[::-1] or [None])[0]


def plot_camera_strip(path: str | Path, data: RunData, frames: int, out: Path) -> str | None:
    ep = pick_strip_episode(data.episodes)
    if ep is not None:
        start, end, title = ep.start_ns, ep.end_ns, ep.label()
    elif data.image_times:
        start, end, title = -1, data.image_times[-1], "recorded frames (no episode records)"
    else:
        return None
    times = data.image_times[bisect.bisect_right(data.image_times, start):
                             bisect.bisect_right(data.image_times, end)]
    wanted = {times[int(i)] for i in np.linspace(0, len(times) - 1, min(frames, len(times)))}
    images: list[tuple[int, np.ndarray]] = []
    for m in read_messages(path, topics=list(data.image_topics), start_ns=start + 1, end_ns=end + 1):
        if m.log_time_ns in wanted and (img := _frame(m.decode())) is not None:
            images.append((m.log_time_ns, img))
            wanted.discard(m.log_time_ns)
    if not images:
        return None
    fig, axes = plt.subplots(1, len(images), figsize=(1.6 * len(images), 1.9), squeeze=False)
    for ax, (when, img) in zip(axes[0], images):
        ax.imshow(img, interpolation="nearest")
        ax.set_axis_off()
        ax.set_title(f"t={(when - images[0][0]) / 1e9:.1f}s", fontsize=7)
    fig.suptitle(f"Camera frames: {title}", fontsize=8)
    return _save(fig, out / "camera_strip.png")


# -- outputs ----------------------------------------------------------------------------------


def episode_rows(episodes: Sequence[Episode], max_steps: int) -> list[dict[str, Any]]:
    rows = []
    for ep in episodes:
        row = asdict(ep)
        row["return"] = row.pop("ret")
        row["finishing_step"] = finishing_step(ep, max_steps)
        rows.append(row)
    return rows


def notes_for(data: RunData, report: ReadReport) -> list[str]:
    notes = []
    if line := report.skipped_line():
        notes.append(line)
    if not data.episodes:
        notes.append("no agent/episode records: the tables are empty")
    orphans = len(data.step_times) - sum(e.step_count for e in data.episodes)
    if orphans > 0:
        notes.append(f"{orphans} agent/step records belong to no finished episode (an "
                     "unfinished episode, or one whose agent/episode record was lost): "
                     "not counted")
    if data.bad_records:
        notes.append(f"{data.bad_records} agent/episode or arena_markers records were unreadable")
    return notes


def write_markdown(out: Path, bag: str, lines: list[str], figures: dict[str, str | None],
                   notes: list[str]) -> None:
    text = ["# sar run report", "", f"Bag: `{bag}`", ""]
    text += [f"> {n}" for n in notes] + ([""] if notes else [])
    text += lines + ["", "## Figures", ""]
    captions = {
        "finishing_steps": "Finishing step per training episode (max steps when failed)",
        "epsilon": "Epsilon per training episode",
        "trajectories": "Bird's-eye odometry trajectories over the arena",
        "camera_strip": "Camera frames of one episode",
        "paths": "Each evaluation episode's path over its arena",
        "episode": "One successful episode: the camera beside the arena from above",
    }
    for key in FIGURES:
        name = figures.get(key)
        text += [f"![{captions[key]}]({name})", ""] if name else [f"- {captions[key]}: "
                                                                   "not drawn (no data)", ""]
    (out / "report.md").write_text("\n".join(text), "utf-8")


def build(path: str | Path, out: Path, config: ReportConfig) -> tuple[dict[str, Any], list[str]]:
    """Read the bag, write every output file; returns (summary, stdout lines)."""
    report = ReadReport(str(path))
    data = collect(path, report)
    eps = data.episodes
    max_steps = config.max_steps or max([e.steps or 0 for e in eps] + [1])
    rows1, rows2 = table1(eps, config.episodes_per_part), table2(eps)
    out.mkdir(parents=True, exist_ok=True)
    figures = {
        "finishing_steps": plot_finishing_steps(eps, max_steps, config.episodes_per_part, out),
        "epsilon": plot_epsilon(eps, out),
        "trajectories": plot_trajectories(path, data, config.trajectories, out),
        "camera_strip": plot_camera_strip(path, data, config.strip_frames, out),
        "paths": plot_paths(path, data, out),
        "episode": animate_episode(path, data, out) if config.animate else None,
    }
    notes = notes_for(data, report)
    summary = {
        "bag": str(path), "episodes_per_part": config.episodes_per_part, "max_steps": max_steps,
        "read": report.to_dict(), "notes": notes, "table1": rows1, "table2": rows2,
        "figures": figures, "episodes": episode_rows(eps, max_steps),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2), "utf-8")
    write_markdown(out, str(path), table_lines(rows1, rows2, config.episodes_per_part, True),
                   figures, notes)
    lines = table_lines(rows1, rows2, config.episodes_per_part, False)
    return summary, lines + [""] + notes + [f"report written to {out}"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag_report", description=__doc__.splitlines()[0])
    parser.add_argument("path", help="bag folder (or one .mcap file) of a sar run")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: <bag folder>/report)")
    parser.add_argument("--episodes-per-part", type=int, default=50,
                        help="training episodes per row of Table 1 (default 50, as the paper)")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="finishing step drawn for failed episodes (default: largest seen)")
    parser.add_argument("--no-animation", action="store_true", help="skip episode.gif")
    return parser


def default_out(path: Path) -> Path:
    return (path if path.is_dir() else path.parent) / "report"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.episodes_per_part < 1:
        print("bag_report: error: --episodes-per-part must be >= 1", file=sys.stderr)
        return 2
    path = Path(args.path)
    out = args.out or default_out(path)
    config = ReportConfig(episodes_per_part=args.episodes_per_part, max_steps=args.max_steps,
                          animate=not args.no_animation)
    try:
        _, lines = build(path, out, config)
    except BagError as exc:
        print(f"bag_report: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"bag_report: error: cannot write the report to {out}: {exc}", file=sys.stderr)
        return 1
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

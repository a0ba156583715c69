"""The report's figures, drawn with matplotlib (headless) from the first pass and, for the few
episodes drawn, their odometry and camera frames read back by time window (no rclpy).

- finishing_steps.png (Fig. 6/7), epsilon.png (Fig. 4), trajectories.png (Fig. 2: bird's-eye
  odometry over the arena drawn from arena_markers), camera_strip.png (Fig. 5).
- paths.png: every evaluation episode's path over its own arena, successes apart from failures;
  episode.gif: the shortest successful episode with frames, the camera beside the top view.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: the report runs on CI and over ssh
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from sar_msgs_py.images import ImageDecodeError, decode, decode_compressed  # noqa: E402

from .reader import read_messages  # noqa: E402
from .report_data import Episode, RunData, Shape, quaternion_yaw  # noqa: E402
from .report_tables import finishing_step  # noqa: E402

# Every figure the report draws, in report.md's order.
FIGURES = ("finishing_steps", "epsilon", "trajectories", "camera_strip", "paths", "episode")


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
        poses.append((m.log_time_ns, float(pose.position.x), float(pose.position.y), quaternion_yaw(pose.orientation)))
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
    frames = _frames(path, data.image_topics, ep.start_ns, ep.end_ns)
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


def _frames(path: str | Path, topics: Sequence[str], start: int, end: int) -> list[tuple[int, np.ndarray]]:
    """(log time, RGB array) of each decodable camera frame in (start, end]."""
    return [(m.log_time_ns, img) for m in read_messages(path, topics=list(topics), start_ns=start + 1, end_ns=end + 1)
            if (img := _frame(m.decode())) is not None]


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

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

The parts: ``report_data`` (the first pass), ``report_tables`` (tables, rows and notes) and
``report_figures`` (the figures); the names callers use are re-exported here.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sar_agent.tables import table1, table2

from .common import BagError
from .reader import BagMessage, ReadReport
from .report_data import IMAGE_TYPES, ODOM_TYPES, Episode, RunData, Shape, collect
from .report_figures import (
    FIGURES,
    animate_episode,
    pick_animated_episode,
    pick_strip_episode,
    pick_trajectories,
    plot_camera_strip,
    plot_epsilon,
    plot_finishing_steps,
    plot_paths,
    plot_trajectories,
)
from .report_tables import episode_rows, finishing_step, notes_for, table_lines

__all__ = [
    "FIGURES", "IMAGE_TYPES", "ODOM_TYPES", "BagMessage", "Episode", "ReadReport", "ReportConfig", "RunData",
    "Shape", "animate_episode", "build", "collect", "default_out", "episode_rows", "finishing_step", "main",
    "notes_for", "pick_animated_episode", "pick_strip_episode", "pick_trajectories", "plot_camera_strip",
    "plot_epsilon", "plot_finishing_steps", "plot_paths", "plot_trajectories", "table_lines", "write_markdown",
]


@dataclass(frozen=True)
class ReportConfig:
    episodes_per_part: int = 50
    max_steps: int | None = None  # None: the largest step count seen
    trajectories: int = 4  # panels in trajectories.png
    strip_frames: int = 8  # frames in camera_strip.png
    animate: bool = True  # episode.gif (one frame per step: a few seconds of matplotlib per episode)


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

"""The report's tables and notes: Table 1 and 2 lines, per-episode rows (pure Python, no rclpy)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from sar_agent.tables import markdown, table1_cells, table2_cells, text

from .read_report import ReadReport
from .report_data import Episode, RunData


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

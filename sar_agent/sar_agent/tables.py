"""The paper's Table 1 and Table 2, and how sar prints them (pure): one implementation for the
agent's log, ``bag_report`` and ``results_table``.

An episode is anything with ``mode``, ``episode``, ``steps`` and ``success`` (``layout`` and
``shift`` optional):
the trainer's ``EpisodeRecord``, or ``bag_report``'s episode rebuilt from a bag.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from sar_sim.arena import PAPER_LAYOUT

if TYPE_CHECKING:
    from sar_agent.run.loop import Runner

# Abdeh et al. 2021: Table 1 (success rate %, minimum steps per training part of 50 episodes) and
# Table 2 (40 evaluation episodes); their random agent never reached the victim in 400 steps.
PAPER_TABLE1: tuple[tuple[int, int], ...] = ((24, 42), (40, 38), (46, 65), (52, 45), (60, 50), (50, 68), (64, 65),
                                             (46, 59))
PAPER_TABLE2: dict[str, float] = {"episodes": 40, "success_rate": 0.56, "average_steps": 242.44, "minimum_steps": 21}
PAPER_TRAINING_TIME = "21 h 7 min"


class Episode(Protocol):
    mode: str
    episode: int | None
    steps: int | None
    success: bool


def summarize(episodes: Iterable[Episode]) -> dict[str, Any]:
    """Table 2's numbers: average steps over all episodes and over the successes, success rate,
    minimum steps of a success (None where there is nothing to average)."""
    episodes = list(episodes)
    steps = [e.steps for e in episodes if e.steps is not None]
    wins = [e.steps for e in episodes if e.success and e.steps is not None]
    successes = sum(1 for e in episodes if e.success)
    return {"episodes": len(episodes), "successes": successes,
            "success_rate": successes / len(episodes) if episodes else None,
            "average_steps": sum(steps) / len(steps) if steps else None,
            "average_steps_successes": sum(wins) / len(wins) if wins else None,
            "minimum_steps": min(wins) if wins else None}


def table1(episodes: Iterable[Episode], episodes_per_part: int) -> list[dict[str, Any]]:
    """Table 1: training episodes per part (part = episode index // episodes_per_part, 1-based)."""
    parts: dict[int, list[Episode]] = {}
    for position, e in enumerate(x for x in episodes if x.mode == "train"):
        index = e.episode if e.episode is not None else position
        parts.setdefault(index // episodes_per_part, []).append(e)
    return [{"part": p + 1, "first_episode": p * episodes_per_part, "last_episode": (p + 1) * episodes_per_part - 1,
             **summarize(members)} for p, members in sorted(parts.items())]


def _condition(e: Episode) -> tuple[str, str]:
    """An episode's (layout, shift); older records without them: the paper's layout, nominal."""
    return getattr(e, "layout", "") or PAPER_LAYOUT, getattr(e, "shift", "")


def table2(episodes: Iterable[Episode]) -> list[dict[str, Any]]:
    """Table 2: one row per non-training mode, layout and shift ("eval" first, then "baseline", then
    "random", then any other; the paper's layout first, then the layouts in the order they ran, and
    in each the nominal row first, then the shifts in the order they ran)."""
    episodes = [e for e in episodes if e.mode != "train"]
    order: dict[tuple[str, str], int] = {}
    for e in episodes:
        layout, shift = _condition(e)
        order.setdefault(("layout", layout), len(order))
        order.setdefault(("shift", shift), len(order))
    keys = sorted({(e.mode, *_condition(e)) for e in episodes},
                  key=lambda k: ({"eval": 0, "baseline": 1, "random": 2}.get(k[0], 3), k[0], k[1] != PAPER_LAYOUT,
                                 order[("layout", k[1])], k[2] != "", order[("shift", k[2])]))
    return [{"mode": mode, "layout": layout, "shift": shift,
             **summarize(e for e in episodes if (e.mode, *_condition(e)) == (mode, layout, shift))}
            for mode, layout, shift in keys]


def missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def rate(value: float | None) -> str:
    """A success rate to the decimal it takes over 40 episodes: 17 of 40 is 42.5 %, not 42 %."""
    return "-" if missing(value) else f"{100 * value:.1f}".removesuffix(".0") + " %"


def number(value: float | None, digits: int = 2) -> str:
    """Steps: an average to ``digits`` decimals, a whole count as it is, '-' when there is none."""
    if missing(value):
        return "-"
    return f"{value:.0f}" if float(value).is_integer() and digits == 0 else f"{value:.{digits}f}"


def table1_cells(rows: Sequence[dict[str, Any]], with_paper: bool = False) -> tuple[list[str], list[list[str]]]:
    head = ["part", "episodes", "success rate", "minimum steps"]
    if with_paper:
        head += ["paper: success rate", "paper: minimum steps"]
    body = []
    for row in rows:
        cells = [f"{row['part']} ({row['first_episode']}-{row['last_episode']})", str(row["episodes"]),
                 rate(row["success_rate"]), number(row["minimum_steps"], 0)]
        if with_paper:
            paper = PAPER_TABLE1[row["part"] - 1] if row["part"] <= len(PAPER_TABLE1) else None
            cells += [f"{paper[0]} %", str(paper[1])] if paper else ["-", "-"]
        body.append(cells)
    return head, body


def table2_cells(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    shifted = any(row.get("shift") for row in rows)
    laid_out = any(row.get("layout", PAPER_LAYOUT) not in ("", PAPER_LAYOUT) for row in rows)
    head = ["mode", *(["layout"] if laid_out else []), *(["shift"] if shifted else []), "episodes", "success rate",
            "average steps", "average steps (successes)", "minimum steps"]
    body = [[row["mode"], *([row.get("layout") or PAPER_LAYOUT] if laid_out else []),
             *([row.get("shift") or "nominal"] if shifted else []), str(row["episodes"]),
             rate(row["success_rate"]), number(row["average_steps"]), number(row.get("average_steps_successes")),
             number(row["minimum_steps"], 0)] for row in rows]
    return head, body


def markdown(head: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in body)]


def text(head: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    """A plain table with right-aligned columns, for terminals and logs."""
    widths = [max(len(cell) for cell in column) for column in zip(head, *body)]
    return ["  ".join(cell.rjust(width) for cell, width in zip(row, widths)) for row in (head, *body)]


def report_run(runner: Runner, log: Callable[[str], Any]) -> None:
    """The paper's tables for what this run did, line by line to ``log`` (as bag_report prints them)."""
    records = runner.records
    if runner.run.mode == "train":
        log(f"Table 1 (training, per part of {runner.run.episodes_per_part} episodes):")
        for line in text(*table1_cells(table1(records, runner.run.episodes_per_part), with_paper=True)):
            log("  " + line)
        if runner.validations:
            log("Validation (greedy, held-out validation arenas), after each part:")
            head, body = table2_cells([{**entry, "mode": f"after part {entry['part']}"}
                                       for entry in runner.validations])
            for line in text(head, body):
                log("  " + line)
            log(f"best.pt holds the weights of part {runner.best_validation['part']}")
    label = (runner.run.mode + (f", layout {runner.run.layout}" if runner.run.layout else "")
             + (f", shift {runner.run.shift}" if runner.run.shift else ""))
    head, (cells,) = table2_cells([{"mode": label, **summarize(records)}])
    log(f"Table 2 ({label}): " + " | ".join(f"{h} {c}" for h, c in zip(head[1:], cells[1:])))

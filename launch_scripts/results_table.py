#!/usr/bin/env python3
"""The README's results table from the JSON summaries the agent writes, next to the paper's.

    .venv/bin/python launch_scripts/results_table.py runs/paper runs/strong

Rows are named after the run folder (by convention the preset's name; a folder kept from an earlier
definition of a preset carries the name that preset has now, e.g. runs/strong_single). Runs that
differ only by a `_seedN` suffix are one configuration: a second table gives, for each one with
two or more seeds, the mean over seeds (greedy, 40 held-out arenas) and the pooled 100-arena rate.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

PAPER = ("Abdeh et al. 2021 (Webots, i5-3230M)", "56%", "242.44", "21", "21 h 7 min")
PAPER_RANDOM = ("Abdeh et al. 2021, random agent", "0%", "400 (limit)", "400 (limit)", "-")
# The paper's Table 1: success rate and minimum steps per training part.
PAPER_TABLE1 = ((24, 42), (40, 38), (46, 65), (52, 45), (60, 50), (50, 68), (64, 65), (46, 59))


def load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def percent(rate: float) -> str:
    return f"{100 * rate:.1f}".removesuffix(".0")


def row(name: str, table2: dict, wall: str) -> tuple[str, ...]:
    minimum = table2["minimum_steps"]
    # One decimal where it takes one: 17 of 40 is 42.5 %, which a whole percent would show as 42.
    return (name, f"{percent(table2['success_rate'])}%", f"{table2['average_steps']:.2f}",
            "-" if minimum is None or (isinstance(minimum, float) and math.isnan(minimum)) else f"{minimum:.0f}",
            wall)


def configuration(run: Path) -> str:
    """The run's configuration: its folder name without a `_seedN` suffix."""
    return re.sub(r"_seed\d+$", "", run.name)


def seed_table(runs: list[Path]) -> list[str]:
    """Per configuration with >= 2 evaluated seeds: greedy success over seeds on 40 and 100 arenas.

    The 100-arena rate pools the episodes of all seeds; its standard error is the binomial one of
    the pooled episodes (the seeds share the same arenas, so it is a lower bound)."""
    groups: dict[str, list[Path]] = {}
    for run in runs:
        groups.setdefault(configuration(run), []).append(run)
    lines = ["| configuration | seeds | success per seed, 40 arenas | mean success, 40 | mean average steps, 40 "
             "| pooled success, 100 arenas |", "|---|---|---|---|---|---|"]
    for name, members in groups.items():
        on40 = [t for t in (load(m / "eval_40_summary.json") for m in members) if t]
        if len(on40) < 2:
            continue
        rates = [t["table2"]["success_rate"] for t in on40]
        steps = [t["table2"]["average_steps"] for t in on40]
        on100 = [t["table2"] for t in (load(m / "eval_100_summary.json") for m in members) if t]
        pooled = "-"
        if on100:
            reached = sum(round(t["success_rate"] * t["episodes"]) for t in on100)
            total = sum(t["episodes"] for t in on100)
            rate = reached / total
            pooled = (f"{reached}/{total} = {percent(rate)} % (SE {100 * math.sqrt(rate * (1 - rate) / total):.1f}, "
                      f"{len(on100)} seed{'s' if len(on100) > 1 else ''})")
        lines.append(f"| `{name}` | {len(on40)} | {' / '.join(percent(r) for r in rates)} % | "
                     f"{percent(sum(rates) / len(rates))} % | {sum(steps) / len(steps):.1f} | {pooled} |")
    return lines if len(lines) > 2 else []


def minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def main(argv: list[str]) -> int:
    rows = [PAPER]
    random_row = None
    for run in map(Path, argv):
        train = load(run / "episodes_summary.json")
        wall_file = run / "train_wall_time.txt"
        wall = wall_file.read_text().split(":")[-1].strip() if wall_file.exists() else ""
        wall = minutes(float(wall.split()[0])) + " (ROS graph)" if wall else (
            minutes(train["wall_time_s"]) if train else "?")
        preset = run.name
        for suffix, policy in (("", "greedy"), ("_best", "greedy, best.pt (validated)"),
                               ("_eps0.05", "epsilon 0.05")):
            for episodes in (40, 100):
                summary = load(run / f"eval_{episodes}{suffix}_summary.json")
                if summary:
                    rows.append(row(f"sar `{preset}`, {policy}, {episodes} held-out arenas", summary["table2"],
                                    wall))
        summary = load(run / "random_40_summary.json")
        if summary and random_row is None:
            random_row = row("sar random agent, 40 held-out arenas", summary["table2"], "-")
    rows.append(PAPER_RANDOM)
    if random_row:
        rows.append(random_row)
    print("| agent | success rate | average steps | minimum steps | training wall time |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    seeds = seed_table(list(map(Path, argv)))
    if seeds:
        print("\nOver seeds (greedy):\n")
        print("\n".join(seeds))
    for run in map(Path, argv):
        train = load(run / "episodes_summary.json")
        if not train:
            continue
        print(f"\nTable 1, `{run.name}` (training, per part of 50 episodes):\n")
        print("| part | episodes | success rate | minimum steps | paper: success rate | paper: minimum steps |")
        print("|---|---|---|---|---|---|")
        for index, part in enumerate(train["table1"]):
            paper = PAPER_TABLE1[index] if index < len(PAPER_TABLE1) else ("-", "-")
            minimum = part["minimum_steps"]
            shown = "-" if isinstance(minimum, float) and math.isnan(minimum) else f"{minimum:.0f}"
            print(f"| {part['first_episode']}-{part['first_episode'] + 49} | {part['episodes']} | "
                  f"{part['success_rate']:.0%} | {shown} | {paper[0]}% | {paper[1]} |")
        if train.get("validation"):
            print(f"\nValidation, `{run.name}` (greedy, after each part; best.pt = the row marked best):\n")
            print("| after part | episodes | success rate | average steps | |")
            print("|---|---|---|---|---|")
            for entry in train["validation"]:
                mark = "best" if entry["part"] == train["best_validation_part"] else ""
                print(f"| {entry['part']} | {entry['episodes']} | {entry['success_rate']:.0%} | "
                      f"{entry['average_steps']:.2f} | {mark} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

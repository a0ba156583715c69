#!/usr/bin/env python3
"""Results tables from the JSON summaries the agent writes (README and docs/results.md are made of them).

    .venv/bin/python launch_scripts/results_table.py runs/paper runs/paper_seed{1,2} runs/strong runs/strong_seed{1,2}
    .venv/bin/python launch_scripts/results_table.py --shifts runs/strong runs/strong_dr ...   # the shift suite
    .venv/bin/python launch_scripts/results_table.py --shifts --split test runs/baseline runs/deploy ...
    .venv/bin/python launch_scripts/results_table.py --runs runs/strong ...   # every evaluation of every run

The suite's rows are every layout (other than the paper's) and every shift; a folder that holds
``baseline_*`` summaries (``-p mode:=baseline``, the hand-written controller) gives the baseline's
rows. Peers' evaluations in a run folder (benchmarks/peers.py: peer_sb3_dqn_eval_40_summary.json) get
rows of their own beside the configuration's.

A configuration is a run folder's name without its `_seedN` suffix (runs/strong_seed1 is `strong`,
seed 1). The headline table gives, per configuration, the default seed's greedy evaluation on the
40 held-out arenas, the mean over its seeds (40 arenas) and the pooled rate over the 100, and the
default seed's training wall time through ROS (``train_wall_time.txt`` of paper_protocol.sh).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sar_agent.tables import PAPER_TABLE2, PAPER_TRAINING_TIME, markdown, number, rate, table1_cells
from sar_sim.arena import LAYOUTS, PAPER_LAYOUT
from sar_sim.randomization import SHIFTS


def load(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.exists() else None


def successes(table2: dict[str, Any]) -> int:
    """Summaries before `successes` was a field hold only the rate: over 40 or 100 episodes exact."""
    return int(table2["successes"]) if "successes" in table2 else round(table2["success_rate"] * table2["episodes"])


@dataclass
class Run:
    folder: Path
    configuration: str
    seed: int
    evaluations: dict[str, dict[str, Any]] = field(default_factory=dict)  # stem (eval_40, eval_40_hires) -> table2
    training: dict[str, Any] | None = None
    wall_seconds: float | None = None

    @classmethod
    def read(cls, folder: Path) -> Run:
        match = re.fullmatch(r"(.*?)(?:_seed(\d+))?", folder.name)
        run = cls(folder, match.group(1), int(match.group(2) or 0))
        for path in sorted(folder.glob("*_summary.json")):
            summary = json.loads(path.read_text())
            stem = path.name.removesuffix("_summary.json")
            if stem == "episodes":
                run.training = summary
            else:
                run.evaluations[stem] = summary["table2"]
        wall = folder / "train_wall_time.txt"
        if wall.exists():
            run.wall_seconds = float(wall.read_text().split(":")[-1].split()[0])
        return run


def group(runs: list[Run]) -> dict[str, list[Run]]:
    groups: dict[str, list[Run]] = {}
    for run in sorted(runs, key=lambda r: (r.configuration, r.seed)):
        groups.setdefault(run.configuration, []).append(run)
    return groups


def pooled(members: list[Run], stem: str) -> str:
    tables = [r.evaluations[stem] for r in members if stem in r.evaluations]
    if not tables:
        return "-"
    reached, total = sum(successes(t) for t in tables), sum(t["episodes"] for t in tables)
    share = reached / total
    return f"{reached}/{total} = {rate(share)} (SE {100 * math.sqrt(share * (1 - share) / total):.1f})"


def mean_over_seeds(members: list[Run], stem: str) -> tuple[str, str, int]:
    """(mean success rate, mean average steps, seeds) of one evaluation over a configuration's seeds."""
    tables = [r.evaluations[stem] for r in members if stem in r.evaluations]
    if not tables:
        return "-", "-", 0
    return (rate(sum(t["success_rate"] for t in tables) / len(tables)),
            number(sum(t["average_steps"] for t in tables) / len(tables)), len(tables))


def headline(runs: list[Run]) -> list[str]:
    head = ["agent", "success, default seed", "average steps, default seed", "mean success over seeds",
            "mean average steps", "seeds", "pooled success, 100 arenas", "training wall time"]
    body = [["Abdeh et al. 2021 (Webots), one run", rate(PAPER_TABLE2["success_rate"]),
             number(PAPER_TABLE2["average_steps"]), "-", "-", "1", "-", PAPER_TRAINING_TIME]]
    random_row = None
    for name, members in group(runs).items():
        default = next((r for r in members if r.seed == 0), members[0])
        if "eval_40" in default.evaluations:
            table = default.evaluations["eval_40"]
            mean, steps, seeds = mean_over_seeds(members, "eval_40")
            wall = f"{default.wall_seconds / 60:.1f} min" if default.wall_seconds else "-"
            body.append([f"sar `{name}`", rate(table["success_rate"]), number(table["average_steps"]), mean, steps,
                         str(seeds), pooled(members, "eval_100"), wall])
        # Peers (benchmarks/peers.py): an off-the-shelf learner at this configuration's env steps.
        for peer in sorted({stem.removeprefix("peer_").removesuffix("_eval_40") for r in members
                            for stem in r.evaluations if stem.startswith("peer_") and stem.endswith("_eval_40")}):
            stem = f"peer_{peer}_eval_40"
            peer_default = next((r for r in members if stem in r.evaluations), None)
            table = peer_default.evaluations[stem] if peer_default is default else None
            mean, steps, seeds = mean_over_seeds(members, stem)
            body.append([f"peer `{peer}` at `{name}`'s env steps", rate(table["success_rate"]) if table else "-",
                         number(table["average_steps"]) if table else "-", mean, steps, str(seeds),
                         pooled(members, f"peer_{peer}_eval_100"), "-"])
        if "baseline_40" in default.evaluations:
            table = default.evaluations["baseline_40"]
            body.append(["sar baseline controller (no learning)", rate(table["success_rate"]),
                         number(table["average_steps"]), "-", "-", "-", pooled(members, "baseline_100"), "-"])
        if random_row is None and "random_40" in default.evaluations:
            table = default.evaluations["random_40"]
            random_row = ["sar random agent", rate(table["success_rate"]), number(table["average_steps"]), "-", "-",
                          "-", "-", "-"]
    return markdown(head, body + ([random_row] if random_row else []))


def _mode_of(members: list[Run]) -> str:
    """eval, or baseline for a folder of the hand-written controller's evaluations."""
    modes = {stem.split("_")[0] for run in members for stem in run.evaluations}
    return "baseline" if "baseline" in modes and "eval" not in modes else "eval"


def shift_table(runs: list[Run], episodes: int, split: str = "validation") -> list[str]:
    """Per configuration: mean greedy success (and average steps) over seeds, nominal (the paper's
    layout), per layout and per shift, on the split's arenas."""
    conditions = ["", *(name for name in LAYOUTS if name != PAPER_LAYOUT), *SHIFTS]
    head = ["configuration", "seeds", *(c or "nominal" for c in conditions)]
    body = []
    for name, members in group(runs).items():
        cells, seeds = [], 0
        prefix = f"{_mode_of(members)}_{episodes}" + ("_test" if split == "test" else "")
        for condition in conditions:
            stem = prefix + (f"_{condition}" if condition else "")
            mean, steps, count = mean_over_seeds(members, stem)
            seeds = max(seeds, count)
            cells.append("-" if count == 0 else f"{mean} / {steps}" + (f" ({count})" if count != seeds else ""))
        if seeds:
            body.append([f"`{name}`", str(seeds), *cells])
    return markdown(head, body)


def run_rows(runs: list[Run]) -> list[str]:
    head = ["run", "evaluation", "episodes", "success rate", "average steps", "minimum steps"]
    body = [[f"`{run.folder.name}`", stem, str(table["episodes"]), rate(table["success_rate"]),
             number(table["average_steps"]), number(table["minimum_steps"], 0)]
            for run in runs for stem, table in sorted(run.evaluations.items())]
    return markdown(head, body)


def training_tables(runs: list[Run]) -> list[str]:
    lines = []
    for run in runs:
        if run.training:
            rows = [{**row, "part": row["first_episode"] // 50 + 1, "last_episode": row["first_episode"] + 49,
                     "minimum_steps": None if row["minimum_steps"] is None or (
                         isinstance(row["minimum_steps"], float) and math.isnan(row["minimum_steps"]))
                     else row["minimum_steps"]} for row in run.training["table1"]]
            lines += [f"Table 1, `{run.folder.name}` (training, per part of 50 episodes):", "",
                      *markdown(*table1_cells(rows, with_paper=True)), ""]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (runs/<configuration>[_seedN])")
    parser.add_argument("--shifts", action="store_true", help="the layouts and the shift suite, on 40 and 100 arenas")
    parser.add_argument("--split", choices=("validation", "test"), default="validation",
                        help="--shifts: the arenas (validation: seed 1 000 000's; test: the held-out split's)")
    parser.add_argument("--runs", dest="per_run", action="store_true", help="every evaluation of every run")
    parser.add_argument("--table1", action="store_true", help="each run's training table")
    args = parser.parse_args(argv)
    runs = [Run.read(folder) for folder in args.runs if folder.is_dir()]
    if args.shifts:
        for episodes in (40, 100):
            print(f"Greedy success / average steps on the {episodes} {args.split} arenas, mean over seeds:\n")
            print("\n".join(shift_table(runs, episodes, args.split)) + "\n")
    elif args.per_run:
        print("\n".join(run_rows(runs)))
    elif args.table1:
        print("\n".join(training_tables(runs)))
    else:
        print("\n".join(headline(runs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

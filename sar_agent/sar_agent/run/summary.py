"""The run's summary: its tables as JSON next to its CSV log (what README tables are made from; pure)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sar_agent.dqn import DQNLearner
from sar_agent.run.config import EVAL, EVAL_SEED_OFFSET, TEST_ARENA_SEED, TEST_SPLIT, TRAIN, VALIDATION_SPLIT, RunConfig
from sar_agent.run.files import RunState
from sar_agent.tables import summarize, table1
from sar_sim.arena import PAPER_LAYOUT


def split_name(run: RunConfig) -> str:
    """Which arenas the run ran on: train, validation (seed 1 000 000's, the presets were chosen
    on), test (TEST_ARENA_SEED's), or the seed it was given."""
    if run.mode == TRAIN:
        return TRAIN
    seed = run.arena_seed
    return {EVAL_SEED_OFFSET: VALIDATION_SPLIT, TEST_ARENA_SEED: TEST_SPLIT}.get(seed, f"seed {seed}")


def run_summary(run: RunConfig, learner: DQNLearner | None, state: RunState, robots: int, wall_time: float,
                best_validation: dict[str, float] | None, checkpoint: Path) -> dict[str, Any]:
    """The summary of what ``state`` holds; ``checkpoint``: the folder's, which eval reads unless
    the run names other weights."""
    summary = {"mode": run.mode, "preset": learner.cfg.preset if learner else run.mode,
               "arena_seed": run.arena_seed, "split": split_name(run), "step_limit": run.step_limit,
               "layout": run.layout or (learner.cfg.layout if run.mode == TRAIN else "")
               or PAPER_LAYOUT, "shift": run.shift,
               "wall_time_s": wall_time, "robots": robots, "table2": summarize(state.records),
               "faults": state.faults}
    if run.mode == TRAIN:
        summary["table1"] = table1(state.records, run.episodes_per_part)
        if state.validations:
            summary["validation"] = state.validations
            summary["best_validation_part"] = best_validation["part"]
    elif run.mode == EVAL:
        summary["checkpoint"] = str(run.checkpoint or checkpoint)
    return summary

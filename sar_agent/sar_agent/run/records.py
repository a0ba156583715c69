"""What a run keeps of its steps and episodes (``StepRecord``, ``EpisodeRecord``) and its log line per episode."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from sar_sim.arena import PAPER_LAYOUT


@dataclass
class StepRecord:
    mode: str
    episode: int
    step: int  # 1-based: the step just taken
    action: int
    reward: float
    epsilon: float
    q_values: list[float]
    distance: float
    stamp_ns: int
    robot: int = 0  # which of the run's robots took it (the index in ``robots``)


@dataclass
class EpisodeRecord:
    mode: str
    part: int
    episode: int
    steps: int
    success: bool
    episode_return: float
    epsilon: float
    loss: float  # mean training loss over the episode, nan when nothing was learned
    arena_seed: int
    arena_index: int
    steps_per_second: float
    wall_time: float  # s, this episode
    final_distance: float
    shift: str = ""  # the simulator's evaluation shift ('' = none)
    robot: int = 0  # which of the run's robots ran it (the index in the agent's ``robots``)
    layout: str = PAPER_LAYOUT  # where its victim and robot were placed (sar_sim.arena.LAYOUTS)

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> EpisodeRecord:
        """From ``asdict`` (a checkpoint's records); fields it no longer has are dropped (timed_out:
        an episode the world broke off is now run again instead of being recorded short)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in row.items() if k in known})


def format_episode(record: EpisodeRecord, total: int, eta_seconds: float, robots: int = 1) -> str:
    """One log line per episode: part, episode, epsilon, steps, success, return, loss, speed, ETA."""
    return (f"[{record.mode}] part {record.part + 1} ep {record.episode + 1:4d}/{total} "
            f"eps {record.epsilon:.2f} steps {record.steps:4d} success {int(record.success)} "
            f"return {record.episode_return:8.2f} loss {record.loss:8.4f} "
            f"{record.steps_per_second:6.1f} steps/s ETA {eta_seconds / 60:5.1f} min"
            + (f" robot {record.robot}" if robots > 1 else ""))


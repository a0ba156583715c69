"""A run's folder and its state: what resuming reads and every round writes (pure, no ROS).

``RunState`` is what a run has done so far, the one record both the training checkpoint and an
evaluation's progress file hold; ``RunFiles`` writes it, the CSV logs and the JSON summary, and
reads it back when the run starts again.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sar_agent.atomic import write_text_atomically
from sar_agent.checkpoint import load_checkpoint, remove_interrupted_saves, save_checkpoint
from sar_agent.dqn import DQNConfig, DQNLearner, saved_config
from sar_agent.replay import ReplayJournal
from sar_agent.run.config import CHECKPOINT_NAME, TRAIN, RunConfig
from sar_agent.run.records import EpisodeRecord


def config_from_state(state: dict[str, Any], fallback: DQNConfig) -> DQNConfig:
    """The learner config a checkpoint was trained with (evaluation must use the same network)."""
    saved = state.get("config", {})
    return saved_config(saved) if saved else fallback


def learner_from_checkpoint(path: Path, fallback: DQNConfig) -> DQNLearner:
    """A learner with a checkpoint's config and online weights: what evaluation needs."""
    weights = load_checkpoint(path)["learner"]
    learner = DQNLearner(config_from_state(weights, fallback))
    learner.load_online_weights(weights["online"])
    return learner


def write_episode_log(path: Path, records: list[EpisodeRecord]) -> None:
    """The whole CSV log, written atomically (a crash leaves the previous complete log)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=[f.name for f in fields(EpisodeRecord)])
    writer.writeheader()
    for record in records:
        writer.writerow(asdict(record))
    write_text_atomically(path, text.getvalue())


def _records(rows: list[dict[str, Any]]) -> list[EpisodeRecord]:
    return [EpisodeRecord.from_dict(row) for row in rows]


@dataclass
class RunState:
    """What a run has done: the training checkpoint holds it (with the learner), an evaluation's
    progress file all but the validations (with the generators it draws from)."""

    records: list[EpisodeRecord] = field(default_factory=list)
    next_episode: int = 0
    # What went wrong and cost time, not results: interruptions (episodes run again after the
    # simulator was lost) and recording_stopped (where bags stop, added by the recorder's owner).
    faults: dict[str, list[Any]] = field(default_factory=lambda: {"interruptions": [], "recording_stopped": []})
    elapsed_s: float = 0.0  # wall s of the rounds done (what a run took; several robots run episodes at once)
    validations: list[dict[str, float]] = field(default_factory=list)  # one summary per validated part
    validation_records: list[EpisodeRecord] = field(default_factory=list)

    def checkpoint(self, learner: dict[str, Any]) -> dict[str, Any]:
        """The checkpoint's payload, around the learner's state."""
        return {"learner": learner, "records": [asdict(r) for r in self.records], "next_episode": self.next_episode,
                "validation_records": [asdict(r) for r in self.validation_records],
                "validations": self.validations, "faults": self.faults, "elapsed_s": self.elapsed_s}

    def progress(self, launch_id: str, generators: dict[str, Any]) -> dict[str, Any]:
        """The progress file's payload: the episodes so far, for a restart with the same launch_id."""
        return {"launch_id": launch_id, "records": [asdict(r) for r in self.records], "faults": self.faults,
                "generators": generators, "elapsed_s": self.elapsed_s}

    def restore_checkpoint(self, payload: dict[str, Any]) -> None:
        self.records = _records(payload["records"])
        self.validation_records = _records(payload.get("validation_records", []))
        self.validations = list(payload.get("validations", []))
        self.next_episode = int(payload["next_episode"])
        self.faults = {**self.faults, **payload.get("faults", {})}
        self.elapsed_s = float(payload.get("elapsed_s", 0.0))

    def restore_progress(self, payload: dict[str, Any]) -> None:
        self.records = _records(payload["records"])
        self.next_episode = len(self.records)
        self.faults = payload["faults"]
        self.elapsed_s = float(payload.get("elapsed_s", 0.0))


class RunFolderBusy(RuntimeError):
    """Another process is running the same mode (the same logs, summary, checkpoint) in this run folder."""


@dataclass
class RunFiles:
    """A run folder: checkpoint (and replay journal) to resume from, CSV logs, JSON summaries (and
    best.pt, which ``sar_agent.run.validation`` writes)."""

    run: RunConfig

    def __post_init__(self) -> None:
        self.run.output_dir.mkdir(parents=True, exist_ok=True)
        self.journal = ReplayJournal(self.run.output_dir / "replay")

    @property
    def checkpoint(self) -> Path:
        return self.run.output_dir / CHECKPOINT_NAME

    @property
    def log_stem(self) -> str:
        """train -> episodes; eval with 40 episodes -> eval_40 (eval_40_eps0.05 when not greedy)."""
        return "episodes" if self.run.mode == TRAIN else self.run.run_stem

    @property
    def progress(self) -> Path:
        """eval / random: where the episodes done so far are kept, for a restart with the same launch_id."""
        return self.run.output_dir / f"{self.log_stem}_progress.json"

    @property
    def lock(self) -> Path:
        return self.run.output_dir / f".{self.log_stem}.lock"

    @contextmanager
    def claimed(self) -> Iterator[None]:
        """This mode's files of the folder (train, eval_40_dim_light, ...) held for one process while it
        runs: a second one writing the same CSV, summary or checkpoint stops at once with a clear error
        instead of interleaving them. Other modes (each shift's evaluation) still run side by side.
        An flock, which the kernel drops when the process dies: a crash leaves no stale lock."""
        fd = os.open(self.lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunFolderBusy(
                    f"another process is running {self.log_stem} in {self.run.output_dir} (it holds "
                    f"{self.lock.name}): wait for it to end, or give this run another output_dir") from None
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())  # who holds it, for a user who looks
            yield
        finally:
            os.close(fd)  # closing the descriptor releases the flock

    # --- after every round --------------------------------------------------------------------
    def store(self, state: RunState, learner: DQNLearner | None, generators: Callable[[], dict[str, Any]],
              replay_changed: bool = True) -> None:
        """The state after a round: the checkpoint (train), the progress (eval / random with a
        launch_id), and the CSV log of every mode."""
        if self.run.mode == TRAIN:
            self.save(learner, state, replay_changed)
        elif self.run.launch_id:
            self.save_progress(state.progress(self.run.launch_id, generators()))
        self.write_log(state.records)

    def save(self, learner: DQNLearner, state: RunState, replay_changed: bool = True) -> None:
        """The checkpoint, after the replay journal: a crash in between leaves a journal segment the
        checkpoint does not reference, which restore ignores. ``replay_changed=False`` after a
        validation, which stores nothing."""
        if replay_changed:
            self.journal.flush(learner.replay, state.next_episode - 1)
        save_checkpoint(self.checkpoint, state.checkpoint(learner.state_dict(include_replay_storage=False)))

    def save_progress(self, payload: dict[str, Any]) -> None:
        write_text_atomically(self.progress, json.dumps(payload))

    def write_log(self, records: list[EpisodeRecord], name: str | None = None) -> None:
        write_episode_log(self.run.output_dir / f"{name or self.log_stem}.csv", records)

    def write_summary(self, summary: dict[str, Any]) -> None:
        write_text_atomically(self.run.output_dir / f"{self.log_stem}_summary.json",
                              json.dumps(summary, indent=2, default=float))

    # --- resuming -----------------------------------------------------------------------------
    def load_training_state(self, learner: DQNLearner, state: RunState) -> None:
        payload = load_checkpoint(self.checkpoint)
        learner.load_state_dict(payload["learner"], journal=self.journal)
        state.restore_checkpoint(payload)

    def resume_training(self, learner: DQNLearner, state: RunState, log: Callable[[str], None]) -> bool:
        """A training run's checkpoint back into ``learner`` and ``state``; False for a fresh run (none)."""
        for leftover in remove_interrupted_saves(self.checkpoint):
            log(f"removed {leftover.name}, left by an interrupted checkpoint save")
        if not self.checkpoint.exists():
            return False
        self.load_training_state(learner, state)
        log(f"resumed from {self.checkpoint} at episode {state.next_episode} "
            f"({len(learner.replay)} transitions in replay)")
        return True

    def learner_to_evaluate(self, fallback: DQNConfig, log: Callable[[str], None]) -> DQNLearner:
        """eval: the weights the run names, else the folder's checkpoint."""
        source = self.run.checkpoint or self.checkpoint
        if not source.exists():
            raise FileNotFoundError(f"no checkpoint to evaluate at {source}")
        learner = learner_from_checkpoint(source, fallback)
        log(f"evaluating {source} (preset {learner.cfg.preset})")
        return learner

    def load_progress(self, launch_id: str) -> dict[str, Any] | None:
        """The progress an earlier start of this launch left, or None (another launch: start afresh)."""
        try:
            state = json.loads(self.progress.read_text())
        except (OSError, ValueError):
            return None
        return state if launch_id and state.get("launch_id") == launch_id else None

    def resume_evaluation(self, state: RunState, set_generators: Callable[[dict[str, Any]], None],
                          log: Callable[[str], None]) -> None:
        """eval / random started again by the same launch (a restarted agent): on from where it stopped."""
        progress = self.load_progress(self.run.launch_id)
        if progress is None:
            return
        state.restore_progress(progress)
        set_generators(progress["generators"])
        log(f"resumed {self.log_stem} at episode {state.next_episode} ({self.progress.name})")

"""The paper's protocol as one readable loop: train, evaluate or act at random (pure, no ROS).

The trainer only needs an env with the Gymnasium API plus ``step_async`` / ``step_wait``; it works
the same on ``DirectEnv`` (in-process) and ``RosEnv`` (over the simulator's topics).
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from sar_agent.atomic import write_text_atomically
from sar_agent.checkpoint import (
    generator_state,
    load_checkpoint,
    remove_interrupted_saves,
    save_checkpoint,
    set_generator_state,
)
from sar_agent.dqn import DQNConfig, DQNLearner, epsilon_at, saved_config
from sar_agent.envs import SimulatorLost
from sar_agent.replay import ReplayJournal
from sar_agent.tables import number, rate, summarize, table1
from sar_agent.task import stalled, victim_targets
from sar_agent.teaching import Teachers
from sar_sim.arena import LAYOUTS, PAPER_LAYOUT
from sar_sim.randomization import SHIFTS

TRAIN, EVAL, RANDOM, BASELINE = "train", "eval", "random", "baseline"
MODES = (TRAIN, EVAL, RANDOM, BASELINE)
VALIDATION_SPLIT, TEST_SPLIT = "validation", "test"
VALIDATE = "validate"  # the mode of validation episodes inside a training run
CHECKPOINT_NAME = "checkpoint.pt"
BEST_NAME = "best.pt"  # the weights that did best in validation (DQNConfig.validation_episodes)
EVAL_SEED_OFFSET = 1_000_000  # evaluation arenas come from a seed training never uses
VALIDATION_SEED_OFFSET = 2_000_000  # nor evaluation
# The test split: arenas of a seed no configuration was chosen on (every preset was chosen on the
# arenas of seed 1 000 000, the validation split). A shipped policy is reported on it once.
TEST_ARENA_SEED = 5_000_000
EVAL_STEP_LIMIT = 400  # the paper's evaluation episodes
# Wall s between two attempts to run a broken episode again: doubling from the first to the longest.
RECONNECT_FIRST_PAUSE_SEC, RECONNECT_LONGEST_PAUSE_SEC = 1.0, 30.0
# Episodes per round with several robots, unless round_episodes says otherwise. A robot that ends
# its episode early waits for the round's longest one: with rounds of one episode per robot, two
# robots stepped 1.47 at a time on average in the protocol (episodes last 30 to 1000 steps), with
# 25 they stepped 1.95 at a time and the run took 16.3 min instead of 26.8 (docs/benchmarks.md).
# The price: a run killed mid-round does that round again.
DEFAULT_ROUND_EPISODES = 25


@dataclass(frozen=True)
class RunConfig:
    mode: str = TRAIN
    episodes: int = 400  # training episodes (paper: 8 parts of 50)
    episodes_per_part: int = 50
    eval_episodes: int = 40  # paper: 40
    max_steps: int = 0  # 0: the paper's limit, 1000 in training and 400 in evaluation
    seed: int = 0  # training arenas are (seed, episode index)
    eval_seed: int = -1  # -1: seed + 1_000_000
    eval_epsilon: float = 0.0  # greedy evaluation, as in the paper
    output_dir: Path = Path("runs/default")
    checkpoint: Path | None = None  # weights to evaluate (eval mode); default: output_dir/checkpoint.pt
    shift: str = ""  # eval / random / baseline: the simulator's shift (sar_sim.randomization.SHIFTS); '' = none
    # eval / random / baseline: where the victim and the robot go (sar_sim.arena.LAYOUTS); '' = the
    # paper's. Training episodes take the learner's own (DQNConfig.layout).
    layout: str = ""
    # eval / random / baseline, unless eval_seed is set: the arenas of the validation split (seed +
    # 1 000 000, which the presets were chosen on) or of the test split (TEST_ARENA_SEED).
    split: str = VALIDATION_SPLIT
    reconnect_timeout: float = 600.0  # wall s a run waits for a lost simulator (then it fails, resumable)
    # eval / random: an evaluation started again with the same launch_id (a supervisor's restart of
    # a dead agent) resumes where it stopped; '' = always from its first episode. Training always resumes.
    launch_id: str = ""
    # Several robots: the episodes handed out between two checkpoints (a round; never across the
    # end of a part); 0 = automatic: one episode with one robot, DEFAULT_ROUND_EPISODES with more.
    # A robot lost runs its round again from the checkpoint.
    round_episodes: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}; got '{self.mode}'")
        if self.shift and (self.mode == TRAIN or self.shift not in SHIFTS):
            raise ValueError(f"shift must be '' or, outside train mode, one of {', '.join(SHIFTS)}; "
                             f"got '{self.shift}' in {self.mode} mode")
        if self.layout and (self.mode == TRAIN or self.layout not in LAYOUTS):
            raise ValueError(f"layout must be '' or, outside train mode, one of {', '.join(LAYOUTS)} (training "
                             f"takes the learner's layout); got '{self.layout}' in {self.mode} mode")
        if self.split not in (VALIDATION_SPLIT, TEST_SPLIT):
            raise ValueError(f"split must be {VALIDATION_SPLIT} or {TEST_SPLIT}, got '{self.split}'")
        if (self.episodes < 0 or self.eval_episodes < 0 or self.episodes_per_part <= 0 or self.max_steps < 0
                or self.round_episodes < 0):
            raise ValueError("episode counts, max_steps and round_episodes must be non-negative "
                             "(episodes_per_part positive)")
        if not 0.0 <= self.eval_epsilon <= 1.0:
            raise ValueError(f"eval_epsilon must be in [0, 1], got {self.eval_epsilon}")
        if not self.reconnect_timeout >= 0:
            raise ValueError(f"reconnect_timeout must be >= 0 s, got {self.reconnect_timeout}")

    @property
    def step_limit(self) -> int:
        return self.max_steps or (1000 if self.mode == TRAIN else EVAL_STEP_LIMIT)

    @property
    def episode_count(self) -> int:
        return self.episodes if self.mode == TRAIN else self.eval_episodes

    @property
    def run_stem(self) -> str:
        """Names this invocation's logs and bag: train, eval_40, eval_40_eps0.05, random_40, baseline_40.

        Evaluating weights other than the run's checkpoint.pt adds their name (eval_40_best), the
        test split "test" (eval_40_test), a layout other than the paper's its name (eval_40_swapped),
        and a shift its own (eval_40_dim_light, eval_40_test_anywhere_grey_walls).
        """
        if self.mode == TRAIN:
            return TRAIN
        stem = f"{self.mode}_{self.eval_episodes}"
        if self.mode == EVAL and self.checkpoint is not None and self.checkpoint.stem != Path(CHECKPOINT_NAME).stem:
            stem += f"_{self.checkpoint.stem}"
        if self.mode == EVAL and self.eval_epsilon > 0:
            stem += f"_eps{self.eval_epsilon:g}"
        if self.split == TEST_SPLIT and self.eval_seed < 0:
            stem += f"_{TEST_SPLIT}"
        if self.layout and self.layout != PAPER_LAYOUT:
            stem += f"_{self.layout}"
        return f"{stem}_{self.shift}" if self.shift else stem

    @property
    def arena_seed(self) -> int:
        if self.mode == TRAIN:
            return self.seed
        if self.eval_seed >= 0:
            return self.eval_seed
        return TEST_ARENA_SEED if self.split == TEST_SPLIT else self.seed + EVAL_SEED_OFFSET

    @property
    def validation_seed(self) -> int:
        return self.seed + VALIDATION_SEED_OFFSET


class FrameStack:
    """The last k camera frames along channels; an episode starts with k copies of its first frame."""

    def __init__(self, k: int) -> None:
        self._frames: deque[np.ndarray] = deque(maxlen=k)

    def reset(self, frame: np.ndarray) -> np.ndarray:
        self._frames.clear()
        self._frames.extend([frame] * self._frames.maxlen)
        return self.observation()

    def push(self, frame: np.ndarray) -> np.ndarray:
        self._frames.append(frame)
        return self.observation()

    def observation(self) -> np.ndarray:
        return self._frames[0] if self._frames.maxlen == 1 else np.concatenate(self._frames, axis=2)

    def latest(self) -> np.ndarray:
        """The newest frame alone (what the baseline controller sees)."""
        return self._frames[-1]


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


class _Transition(NamedTuple):
    """One step, kept until it is stored (during the next step's simulation)."""

    obs: np.ndarray
    action: int
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    record: StepRecord
    stalled: bool  # the robot neither moved nor turned (task.stalled)
    robot: int
    aux_target: tuple[float, ...] | None  # task.victim_targets at obs, when the learner predicts them
    demonstration: bool  # the teacher chose the action (DQNConfig.demo_episodes)
    teacher_action: int  # the planner's label for obs (DQNConfig.teacher_labels); -1: none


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


class RunHooks(Protocol):
    def on_run_start(self, mode: str, first_episode: int) -> None: ...  # after resuming (0: a fresh run)
    def on_episode_start(self, mode: str, episode: int, robot: int) -> None: ...  # before the env resets
    def on_step(self, record: StepRecord) -> None: ...
    # The episode just ended (its robot may start the next one at once); before the checkpoint.
    def on_episode_finished(self, record: EpisodeRecord) -> None: ...
    # After the checkpoint that holds it (of its round).
    def on_episode_end(self, record: EpisodeRecord) -> None: ...
    # The world of one robot was lost: each episode its round had begun (on ``robot``) runs again.
    def on_episode_broken(self, mode: str, episode: int, robot: int) -> None: ...


class NoHooks:
    def on_run_start(self, mode: str, first_episode: int) -> None:
        pass

    def on_episode_start(self, mode: str, episode: int, robot: int) -> None:
        pass

    def on_episode_broken(self, mode: str, episode: int, robot: int) -> None:
        pass

    def on_step(self, record: StepRecord) -> None:
        pass

    def on_episode_finished(self, record: EpisodeRecord) -> None:
        pass

    def on_episode_end(self, record: EpisodeRecord) -> None:
        pass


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


def format_episode(record: EpisodeRecord, total: int, eta_seconds: float, robots: int = 1) -> str:
    """One log line per episode: part, episode, epsilon, steps, success, return, loss, speed, ETA."""
    return (f"[{record.mode}] part {record.part + 1} ep {record.episode + 1:4d}/{total} "
            f"eps {record.epsilon:.2f} steps {record.steps:4d} success {int(record.success)} "
            f"return {record.episode_return:8.2f} loss {record.loss:8.4f} "
            f"{record.steps_per_second:6.1f} steps/s ETA {eta_seconds / 60:5.1f} min"
            + (f" robot {record.robot}" if robots > 1 else ""))


def write_episode_log(path: Path, records: list[EpisodeRecord]) -> None:
    """The whole CSV log, written atomically (a crash leaves the previous complete log)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=[f.name for f in fields(EpisodeRecord)])
    writer.writeheader()
    for record in records:
        writer.writerow(asdict(record))
    write_text_atomically(path, text.getvalue())


@dataclass
class ModelSelection:
    """Greedy validation at the end of parts (DQNConfig.validation_episodes) and the best of them.

    Validation arenas come from a seed of their own (run seed + 2 000 000): disjoint from training
    and from evaluation. The best validated weights (success rate, then fewer steps; a tie goes to
    the later ones) are what best.pt holds.
    """

    dqn: DQNConfig
    run: RunConfig
    validations: list[dict[str, float]] = field(default_factory=list)  # one summary per validated part
    records: list[EpisodeRecord] = field(default_factory=list)

    def due(self, next_episode: int) -> int | None:
        """The 1-based part whose end is to be validated now, if any (not yet validated)."""
        per_part = self.run.episodes_per_part
        if self.run.mode != TRAIN or self.dqn.validation_episodes == 0 or next_episode == 0:
            return None
        if next_episode % per_part != 0:
            return None
        part = next_episode // per_part
        done = {int(v["part"]) for v in self.validations}
        return part if part >= self.dqn.validation_from_part and part not in done else None

    def add(self, part: int, records: list[EpisodeRecord]) -> dict[str, float]:
        entry = {"part": part, **summarize(records)}
        self.validations.append(entry)
        self.records.extend(records)
        return entry

    @property
    def best(self) -> dict[str, float] | None:
        """The validation summary of the weights in best.pt (the last of equally good ones)."""
        best = None
        for entry in self.validations:
            if best is None or _validation_score(entry) >= _validation_score(best):
                best = entry
        return best


class RunFolderBusy(RuntimeError):
    """Another process is running the same mode (the same logs, summary, checkpoint) in this run folder."""


@dataclass
class RunFiles:
    """A run folder: checkpoint (and replay journal) to resume from, CSV logs, JSON summaries, best.pt."""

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

    def save(self, learner: DQNLearner, records: list[EpisodeRecord], next_episode: int,
             selection: ModelSelection, faults: dict[str, list[Any]], replay_changed: bool = True,
             elapsed_s: float = 0.0) -> None:
        """The checkpoint, after the replay journal: a crash in between leaves a journal segment the
        checkpoint does not reference, which restore ignores. ``replay_changed=False`` after a
        validation, which stores nothing."""
        if replay_changed:
            self.journal.flush(learner.replay, next_episode - 1)
        save_checkpoint(self.checkpoint, {
            "learner": learner.state_dict(include_replay_storage=False),
            "records": [asdict(r) for r in records], "next_episode": next_episode,
            "validation_records": [asdict(r) for r in selection.records],
            "validations": selection.validations, "faults": faults, "elapsed_s": elapsed_s})

    def save_progress(self, state: dict[str, Any]) -> None:
        write_text_atomically(self.progress, json.dumps(state))

    def load_progress(self, launch_id: str) -> dict[str, Any] | None:
        """The progress an earlier start of this launch left, or None (another launch: start afresh)."""
        try:
            state = json.loads(self.progress.read_text())
        except (OSError, ValueError):
            return None
        return state if launch_id and state.get("launch_id") == launch_id else None

    def write_log(self, records: list[EpisodeRecord], name: str | None = None) -> None:
        write_episode_log(self.run.output_dir / f"{name or self.log_stem}.csv", records)

    def save_best(self, learner: DQNLearner, entry: dict[str, float], next_episode: int) -> None:
        """best.pt: what evaluation needs (config and online weights) and why they were chosen."""
        save_checkpoint(self.run.output_dir / BEST_NAME, {
            "learner": {"config": learner.cfg.to_dict(), "online": learner.online.state_dict()},
            "validation": dict(entry), "next_episode": next_episode})

    def write_summary(self, summary: dict[str, Any]) -> None:
        write_text_atomically(self.run.output_dir / f"{self.log_stem}_summary.json",
                              json.dumps(summary, indent=2, default=float))


class RobotLost(Exception):
    """One robot's world was lost inside a round (the round runs again without it)."""

    def __init__(self, robot: int, error: SimulatorLost, begun: list[tuple[int, int]]) -> None:
        super().__init__(f"robot {robot}: {error}")
        self.robot, self.error, self.begun = robot, error, begun  # begun: (episode, robot) in the round


@dataclass
class _Outage:
    since: float  # monotonic s of the first loss
    reason: str
    pause: float  # s until the next try, doubling per failed try
    retry_at: float


@dataclass
class _Episode:
    """One robot's episode under way."""

    robot: int
    episode: int
    mode: str
    epsilon: float
    arena_seed: int
    options: dict[str, Any]
    frames: FrameStack
    obs: np.ndarray
    action: int
    q_values: list[float]
    distance: float
    pose: Any
    victim: Any  # the victim's position at obs, when the env reports it
    started: float  # perf_counter s, after the reset
    steps: int = 0
    episode_return: float = 0.0
    success: bool = False
    losses: list[float] = field(default_factory=list)
    unfinished: _Transition | None = None  # the previous step, stored while the next one runs
    demonstration: bool = False  # a training episode the teacher drives (DQNConfig.demo_episodes)
    teacher_action: int = -1  # the planner's label for obs (teacher_labels, teacher_mix); -1: none


@dataclass
class Runner:
    """Runs one mode of the protocol on an env: the episode loop; resumable in train mode.

    An episode the world breaks off (``SimulatorLost``: the simulator died, restarted or went
    silent) leaves nothing behind: the learner goes back to the state it began the episode with
    (in training: the last checkpoint, exactly what a restarted agent resumes from), and the
    episode runs again from its start once the simulator is back.
    """

    env: Any  # one env, or a list of them: several robots stepping together (``robots``)
    run: RunConfig
    dqn: DQNConfig
    hooks: RunHooks = field(default_factory=NoHooks)
    log: Callable[[str], None] = print
    should_stop: Callable[[], bool] = lambda: False
    records: list[EpisodeRecord] = field(default_factory=list)
    # What went wrong and cost time, not results: interruptions (episodes run again after the
    # simulator was lost) and recording_stopped (where bags stop, added by the recorder's owner).
    faults: dict[str, list[Any]] = field(default_factory=lambda: {"interruptions": [], "recording_stopped": []})

    def __post_init__(self) -> None:
        self.envs: list[Any] = list(self.env) if isinstance(self.env, (list, tuple)) else [self.env]
        if not self.envs:
            raise ValueError("a run needs at least one env")
        self._robot_names = [str(getattr(env, "robot_name", "") or index) for index, env in enumerate(self.envs)]
        self._down: dict[int, _Outage] = {}  # robots whose world was lost, by index
        self.files = RunFiles(self.run)
        self.selection = ModelSelection(self.dqn, self.run)
        self.learner = DQNLearner(self.dqn) if self.run.mode in (TRAIN, EVAL) else None
        # baseline mode, and training's teachers (demonstrations, the planner's labels), one per robot.
        self.teachers = Teachers(len(self.envs), self.run.mode == BASELINE, self.run.mode == TRAIN, self.dqn)
        self._random_actions = np.random.default_rng(np.random.SeedSequence([self.run.seed, 7]))
        self.next_episode = 0
        self.elapsed_s = 0.0  # wall s of the rounds done (what a run took; several robots run episodes at once)

    @property
    def validations(self) -> list[dict[str, float]]:
        return self.selection.validations

    @property
    def best_validation(self) -> dict[str, float] | None:
        return self.selection.best

    @property
    def log_stem(self) -> str:
        return self.files.log_stem

    # --- set-up ---------------------------------------------------------------------------
    def prepare(self) -> None:
        """Resume a training run from its checkpoint (a fresh one writes its first checkpoint, the
        state a broken first episode goes back to), or load the weights to evaluate."""
        path = self.files.checkpoint
        if self.run.mode == TRAIN:
            for leftover in remove_interrupted_saves(path):
                self.log(f"removed {leftover.name}, left by an interrupted checkpoint save")
            if path.exists():
                self._load_training_state()
                self.log(f"resumed from {path} at episode {self.next_episode} "
                         f"({len(self.learner.replay)} transitions in replay)")
            else:
                self._persist()
        else:
            if self.run.mode == EVAL:
                source = self.run.checkpoint or path
                if not source.exists():
                    raise FileNotFoundError(f"no checkpoint to evaluate at {source}")
                self.learner = learner_from_checkpoint(source, self.dqn)
                self.log(f"evaluating {source} (preset {self.learner.cfg.preset})")
            self._resume_evaluation()

    def _load_training_state(self) -> None:
        payload = load_checkpoint(self.files.checkpoint)
        self.learner.load_state_dict(payload["learner"], journal=self.files.journal)
        self.records = [EpisodeRecord.from_dict(row) for row in payload["records"]]
        self.selection.records = [EpisodeRecord.from_dict(row) for row in payload.get("validation_records", [])]
        self.selection.validations = list(payload.get("validations", []))
        self.next_episode = int(payload["next_episode"])
        self.faults = {**self.faults, **payload.get("faults", {})}
        self.elapsed_s = float(payload.get("elapsed_s", 0.0))

    def _resume_evaluation(self) -> None:
        """eval / random started again by the same launch (a restarted agent): on from where it stopped."""
        progress = self.files.load_progress(self.run.launch_id)
        if progress is None:
            return
        self.records = [EpisodeRecord.from_dict(row) for row in progress["records"]]
        self.next_episode = len(self.records)
        self.faults = progress["faults"]
        self.elapsed_s = float(progress.get("elapsed_s", 0.0))
        self._set_generators(progress["generators"])
        self.log(f"resumed {self.log_stem} at episode {self.next_episode} ({self.files.progress.name})")

    # --- the loop -------------------------------------------------------------------------
    def execute(self) -> list[EpisodeRecord]:
        """Run (or resume) this mode's episodes to the end or to a stop; the folder's files for the
        mode are held for this process meanwhile (``RunFolderBusy`` if another holds them)."""
        with self.files.claimed():
            return self._execute()

    def _execute(self) -> list[EpisodeRecord]:
        self.prepare()
        self.hooks.on_run_start(self.run.mode, self.next_episode)
        total, started = self.run.episode_count, time.perf_counter()
        done_at_start = self.next_episode
        while not self.should_stop() and self._validate_if_due() and self.next_episode < total:
            round_started = time.perf_counter()
            records = self._whole_round(self._next_round(), self.run.mode, self.run.arena_seed, self.run.step_limit)
            if records is None:
                break
            self.elapsed_s += time.perf_counter() - round_started
            self.records.extend(records)
            self.next_episode += len(records)
            self._pretrain_if_due()
            self._persist()
            done = self.next_episode - done_at_start
            eta = (time.perf_counter() - started) / done * (total - self.next_episode)
            for record in records:
                self.hooks.on_episode_end(record)
                self.log(format_episode(record, total, eta, len(self.envs)))
        if self.complete:
            # One robot: the episodes' wall times, as always; several: the rounds', as the run took them.
            self.write_summary(sum(r.wall_time for r in self.records) if len(self.envs) == 1 else self.elapsed_s)
        return self.records

    @property
    def complete(self) -> bool:
        """Every episode of the run done, and every validation due (a stop can come before either)."""
        return self.next_episode >= self.run.episode_count and self.selection.due(self.next_episode) is None

    def _next_round(self) -> range:
        """The episodes handed out before the next checkpoint (RunConfig.round_episodes),
        never across the end of a part (where validation and Table 1 look)."""
        start, per_part = self.next_episode, self.run.episodes_per_part
        robots = len(self.envs)
        size = self.run.round_episodes or (1 if robots == 1 else max(robots, DEFAULT_ROUND_EPISODES))
        stop = min(start + size, self.run.episode_count, (start // per_part + 1) * per_part)
        if self.run.mode == TRAIN and start < self.dqn.demo_episodes:  # nor across the last demonstration
            stop = min(stop, self.dqn.demo_episodes)
        return range(start, stop)

    def _pretrain_if_due(self) -> None:
        """DQfD's pre-training once the round of the last demonstration episode is done, before its
        checkpoint: a resumed run starts either before both (and runs them again) or after both."""
        if self.run.mode != TRAIN or not self.dqn.demo_pretrain_steps or self.next_episode != self.dqn.demo_episodes:
            return
        losses = self.learner.pretrain()
        self.log(f"[train] pre-trained on {self.learner.replay.demonstrations} demonstration transitions: "
                 f"{len(losses)} gradient steps, loss {losses[0]:.4f} -> {losses[-1]:.4f}")

    # --- a lost world ----------------------------------------------------------------------
    def _whole_round(self, episodes: range, mode: str, arena_seed: int, step_limit: int,
                     part: int | None = None) -> list[EpisodeRecord] | None:
        """A round of episodes on the robots that answer, run again from its start for as long as
        a world breaks it off (a robot lost is left out and tried again later; with none left the
        run waits up to reconnect_timeout); None when the run is asked to stop while it waits."""
        lost_since, first_reason, lost_robots = None, "", []
        while True:
            robots = self._robots_to_use()
            if robots:
                generators = self._generators()
                try:
                    records = self._run_round(episodes, robots, mode, arena_seed, step_limit, part)
                    break
                except RobotLost as lost:
                    for episode, robot in lost.begun:
                        self.hooks.on_episode_broken(mode, episode, robot)
                    self._rewind(mode, generators)
                    self._mark_down(lost.robot, lost.error, mode, episodes.start)
                    if lost_since is None:
                        lost_since, first_reason = time.monotonic(), str(lost.error)
                    lost_robots.append(lost.robot)
            self._check_outage_timeout()
            if len(self._down) < len(self.envs):  # robots left: the round runs again at once
                if self.should_stop():
                    return None
            elif not self._pause(self._seconds_to_next_retry()):
                return None
        if lost_since is not None:
            waited = time.monotonic() - lost_since
            entry: dict[str, Any] = {"mode": mode, "episode": episodes.start, "reason": first_reason,
                                     "lost_s": round(waited, 3)}
            if len(self.envs) > 1:
                entry["robots_lost"] = lost_robots
            self.faults["interruptions"].append(entry)
            self.log(f"[{mode}] simulator back after {waited:.1f} s: {self._round_name(episodes)} ran again from "
                     "the start")
        self._note_robots_back(mode, robots)
        return records

    def _round_name(self, episodes: range) -> str:
        first, last = episodes.start + 1, episodes.stop
        return f"episode {first}" if first == last else f"episodes {first}-{last}"

    def _robots_to_use(self) -> list[int]:
        """Robots up, and robots down whose next try is due and that answer again (reconnected)."""
        now, robots = time.monotonic(), []
        for robot, env in enumerate(self.envs):
            outage = self._down.get(robot)
            if outage is not None:
                if now < outage.retry_at or not getattr(env, "available", lambda: True)():
                    continue
                if hasattr(env, "reconnect"):
                    env.reconnect()
            robots.append(robot)
        return robots

    def _mark_down(self, robot: int, error: SimulatorLost, mode: str, episode: int) -> None:
        now, outage = time.monotonic(), self._down.get(robot)
        if outage is None:
            self._down[robot] = _Outage(now, str(error), RECONNECT_FIRST_PAUSE_SEC, now + RECONNECT_FIRST_PAUSE_SEC)
            others = len(self.envs) - len(self._down)
            where = (f"robot {robot} ({self._robot_names[robot]}) lost" if len(self.envs) > 1 else "broken off")
            then = (f"The round runs again from its start on the {others} other robot(s), and robot {robot} is "
                    "tried again as it comes back" if others else
                    f"Waiting up to {self.run.reconnect_timeout:.0f} s for the simulator (its reset service and "
                    "observations); the episode then runs again from its start")
            self.log(f"[{mode}] episode {episode + 1} {where}: {error}. {then}")
        else:
            outage.pause = min(2.0 * outage.pause, RECONNECT_LONGEST_PAUSE_SEC)
            outage.retry_at = now + outage.pause

    def _check_outage_timeout(self) -> None:
        if len(self._down) < len(self.envs):
            return
        since = min(outage.since for outage in self._down.values())
        if time.monotonic() - since > self.run.reconnect_timeout:
            reason = self._down[min(self._down, key=lambda r: self._down[r].since)].reason
            raise TimeoutError(f"the simulator did not come back within {self.run.reconnect_timeout:.0f} s "
                               f"({reason}); start the run again once it runs: it resumes from its last "
                               "checkpoint")

    def _seconds_to_next_retry(self) -> float:
        return max(0.0, min(o.retry_at for o in self._down.values()) - time.monotonic()) if self._down else 0.0

    def _note_robots_back(self, mode: str, robots: list[int]) -> None:
        """Robots down that just ran a whole round are up again."""
        for robot in [r for r in robots if r in self._down]:
            outage = self._down.pop(robot)
            if len(self.envs) > 1:
                self.log(f"[{mode}] robot {robot} ({self._robot_names[robot]}) back after "
                         f"{time.monotonic() - outage.since:.1f} s")

    def _pause(self, seconds: float) -> bool:
        """Sleeps, waking for a stop request; False if the run is to stop."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if self.should_stop():
                return False
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))
        return not self.should_stop()

    def _generators(self) -> dict[str, Any]:
        """The random generators an episode draws from outside training (acting, random actions)."""
        states = {"random": generator_state(self._random_actions)}
        if self.learner is not None:
            states["act"] = generator_state(self.learner.act_rng)
        return states

    def _set_generators(self, states: dict[str, Any]) -> None:
        set_generator_state(self._random_actions, states["random"])
        if self.learner is not None and "act" in states:
            set_generator_state(self.learner.act_rng, states["act"])

    def _rewind(self, mode: str, generators: dict[str, Any]) -> None:
        """Back to the state the broken round began with: a training round to the last checkpoint
        (written after every round), any other to its generators."""
        if mode == TRAIN:
            self.learner.settle()  # no update may still write the weights being replaced
            faults = self.faults  # what happened since the checkpoint happened all the same
            self._load_training_state()
            self.faults = faults
        else:
            self._set_generators(generators)

    def _epsilon(self, episode: int) -> float:
        if self.run.mode == TRAIN:
            return epsilon_at(episode, self.dqn)
        return {RANDOM: 1.0, BASELINE: 0.0}.get(self.run.mode, self.run.eval_epsilon)

    def _stamp(self, robot: int, info: dict[str, Any]) -> int:
        """Sim time of the env's latest observation (an env attribute: info must not depend on history)."""
        return int(getattr(self.envs[robot], "stamp_ns", info.get("stamp_ns", 0)))

    def _choose_actions(self, runs: list[_Episode]) -> None:
        """The next action of each episode under way, in robot order: the baseline controller's (baseline
        mode, its demonstrations), the planner's (its demonstrations, the steps teacher_mix gives it),
        else one forward pass for all of them (``DQNLearner.act_batch``), each robot drawing as if it
        acted alone. The planner labels every training step it can (teacher_labels)."""
        learned = []
        for run in runs:
            run.teacher_action = self.teachers.planner_label(run.robot, run.mode == TRAIN, run.pose)
            if run.mode == BASELINE or (run.demonstration and self.teachers.baseline_drives):
                run.action, run.q_values = self.teachers.seeker_action(run.robot, run.frames.latest()), []
            elif run.teacher_action >= 0 and (run.demonstration
                                              or self.teachers.planner_takes(run.episode, run.steps)):
                run.action, run.q_values = run.teacher_action, []
            elif self.learner is None:
                run.action, run.q_values = int(self._random_actions.integers(self.envs[0].action_space.n)), []
            else:
                learned.append(run)
        if not learned:
            return
        chosen = self.learner.act_batch([run.obs for run in learned], [run.epsilon for run in learned],
                                        [run.robot for run in learned], [run.steps == 0 for run in learned])
        for run, (action, q_values) in zip(learned, chosen):
            run.action, run.q_values = action, [float(q) for q in q_values]

    # --- a round: robots step together ----------------------------------------------------
    def _run_round(self, episodes: range, robots: list[int], mode: str, arena_seed: int, step_limit: int,
                   part: int | None) -> list[EpisodeRecord]:
        """The round's episodes on ``robots``, handed out in order (the lowest robot first) as robots
        become free. Each tick all robots under way step together: one forward pass chooses every
        robot's action, every command goes out, then the previous steps are stored and learned from
        (one update check per env step), then every observation comes in, in robot order (a robot
        whose episode ended starts its next one). The order depends on episode lengths alone, so a
        run is the same whatever the timing; with one robot it is one episode, exactly as always."""
        training = mode == TRAIN
        queue, active = deque(episodes), {}
        begun: list[tuple[int, int]] = []
        finished: list[EpisodeRecord] = []
        robot = robots[0]
        try:
            for robot in robots:
                if queue:
                    begun.append((queue[0], robot))
                    active[robot] = self._begin_episode(robot, queue.popleft(), mode, arena_seed, step_limit)
            while active:
                ticking = sorted(active)
                self._choose_actions([active[robot] for robot in ticking])
                for robot in ticking:
                    self.envs[robot].step_async(active[robot].action)
                for robot in ticking:
                    self._learn_while_stepping(active[robot], training)
                for robot in ticking:
                    if not self._step_episode(active[robot], training):
                        continue
                    finished.append(self._end_episode(active.pop(robot), training, part))
                    getattr(self.hooks, "on_episode_finished", lambda _record: None)(finished[-1])
                    if queue:
                        begun.append((queue[0], robot))
                        active[robot] = self._begin_episode(robot, queue.popleft(), mode, arena_seed, step_limit)
        except SimulatorLost as error:
            raise RobotLost(robot, error, begun) from error
        return sorted(finished, key=lambda record: record.episode)

    def _begin_episode(self, robot: int, episode: int, mode: str, arena_seed: int, step_limit: int) -> _Episode:
        training = mode == TRAIN
        demonstration = training and episode < self.dqn.demo_episodes
        # Validation is greedy, and a demonstration draws nothing.
        epsilon = self._epsilon(episode) if mode == self.run.mode and not demonstration else 0.0
        evaluating = mode in (EVAL, RANDOM, BASELINE)
        options = {"arena_seed": arena_seed, "arena_index": episode, "max_steps": step_limit,
                   # Training and validation episodes are laid out as the learner's preset says; the
                   # others as the run says ('' : the paper's).
                   "layout": self.run.layout if evaluating else self.learner.cfg.layout,
                   # Training episodes are randomized as the learner's preset says; the others as the
                   # simulator itself is set up ('' : nominal unless its randomize.* say otherwise).
                   "randomization": self.learner.cfg.randomization if training else "",
                   "shift": self.run.shift if evaluating else ""}
        self.hooks.on_episode_start(mode, episode, robot)  # first, so a recorder sees the reset too
        obs, info = self.envs[robot].reset(options=options)
        self.teachers.begin(robot, training, demonstration, (arena_seed, episode, options["layout"]),
                            info.get("victim"))
        frames = FrameStack(self.learner.cfg.frame_stack if self.learner else 1)
        obs = frames.reset(obs)
        # The first action comes with the other robots' (_choose_actions).
        return _Episode(robot, episode, mode, epsilon, arena_seed, options, frames, obs, -1, [],
                        float(info.get("distance", math.nan)), info.get("pose"), info.get("victim"),
                        time.perf_counter(), demonstration=demonstration)

    def _learn_while_stepping(self, run: _Episode, training: bool) -> None:
        """While the simulator (another process, under ROS) moves the robot: store the previous
        step and learn. Same order of replay writes, updates and RNG draws as storing it before
        acting, so results do not depend on it; only the waiting overlaps."""
        if run.unfinished is not None:
            self._finish(run.unfinished, training)
            run.unfinished = None
        loss = self.learner.train_step_if_due() if training else None
        if loss is not None:
            run.losses.append(loss)

    def _step_episode(self, run: _Episode, training: bool) -> bool:
        """Takes the robot's observation; True if its episode ended with it (else its next action is
        still to be chosen)."""
        next_obs, reward, terminated, truncated, info = self.envs[run.robot].step_wait()
        next_obs = run.frames.push(next_obs)
        run.steps += 1
        run.episode_return += reward
        run.distance = float(info.get("distance", math.nan))
        next_pose = info.get("pose")
        transition = _Transition(run.obs, run.action, float(reward), next_obs, terminated, truncated,
                                 StepRecord(run.mode, run.episode, run.steps, run.action, float(reward), run.epsilon,
                                            run.q_values, run.distance, self._stamp(run.robot, info), run.robot),
                                 run.pose is not None and next_pose is not None and stalled(run.pose, next_pose),
                                 run.robot, self._aux_target(run), run.demonstration, run.teacher_action)
        run.pose, run.victim = next_pose, info.get("victim")
        if terminated or truncated:
            self._finish(transition, training)
            run.success = bool(terminated)
            return True
        run.obs = next_obs
        run.unfinished = transition
        return False

    def _aux_target(self, run: _Episode) -> tuple[float, ...] | None:
        """Where the victim was at the step's observation, for a learner with an auxiliary head."""
        if self.learner is None or not self.learner.aux_size:
            return None
        return victim_targets(run.pose, run.victim)

    def _end_episode(self, run: _Episode, training: bool, part: int | None) -> EpisodeRecord:
        if training:  # a background update (async_update) lands inside its episode, before the checkpoint
            last_loss = self.learner.settle()
            if last_loss is not None:
                run.losses.append(last_loss)
        wall = time.perf_counter() - run.started
        return EpisodeRecord(run.mode, run.episode // self.run.episodes_per_part if part is None else part,
                             run.episode, run.steps, run.success, float(run.episode_return), run.epsilon,
                             float(np.mean(run.losses)) if run.losses else math.nan, run.arena_seed, run.episode,
                             run.steps / wall if wall > 0 else 0.0, wall, run.distance, run.options["shift"],
                             run.robot, run.options["layout"] or PAPER_LAYOUT)

    # --- validation (model selection) -----------------------------------------------------
    def _validate_if_due(self) -> bool:
        """Validates the part just finished when due; False if stopped part-way (nothing is kept)."""
        part = self.selection.due(self.next_episode)
        if part is None:
            return True
        # Validation must not move the training trajectory: the greedy policy still draws from
        # act_rng (whether to explore), so its state is put back afterwards.
        act_rng_state = generator_state(self.learner.act_rng)
        try:
            records = self._validation_episodes(part)
        finally:
            set_generator_state(self.learner.act_rng, act_rng_state)
        if records is None:
            return False
        entry = self.selection.add(part, records)
        best = self.selection.best
        if best is entry:
            self.files.save_best(self.learner, entry, self.next_episode)
        self._persist(replay_changed=False)
        self.files.write_log(self.selection.records, "validation")
        self.log(f"[validate] part {part}: success {rate(entry['success_rate'])}, average steps "
                 f"{number(entry['average_steps'])} over {entry['episodes']} validation arenas; best so far: "
                 f"part {best['part']}")
        return True

    def _validation_episodes(self, part: int) -> list[EpisodeRecord] | None:
        count, records, started = self.dqn.validation_episodes, [], time.perf_counter()
        for index in range(count):
            if self.should_stop():
                return None
            # The evaluation limit, unless the run sets its own (then it holds for validation too).
            round_records = self._whole_round(range(index, index + 1), VALIDATE, self.run.validation_seed,
                                              self.run.max_steps or EVAL_STEP_LIMIT, part=part - 1)
            if round_records is None:
                return None
            record = round_records[0]
            records.append(record)
            self.hooks.on_episode_end(record)
            self.log(format_episode(record, count, (time.perf_counter() - started) / (index + 1) * (count - index - 1)))
        return records

    def _finish(self, transition: _Transition, training: bool) -> None:
        """Replay (when training) and the step hooks (live state, recorder) for one finished step."""
        if training:
            self.learner.observe(transition.obs, transition.action, transition.reward, transition.next_obs,
                                 transition.terminated, transition.truncated, transition.stalled, transition.robot,
                                 transition.aux_target, transition.demonstration,
                                 transition.teacher_action if transition.teacher_action >= 0 else None)
        self.hooks.on_step(transition.record)

    # --- persistence ----------------------------------------------------------------------
    def _persist(self, replay_changed: bool = True) -> None:
        if self.run.mode == TRAIN:
            self.files.save(self.learner, self.records, self.next_episode, self.selection, self.faults,
                            replay_changed, self.elapsed_s)
        elif self.run.launch_id:
            self.files.save_progress({"launch_id": self.run.launch_id, "records": [asdict(r) for r in self.records],
                                      "faults": self.faults, "generators": self._generators(),
                                      "elapsed_s": self.elapsed_s})
        self.files.write_log(self.records)

    @property
    def _split(self) -> str:
        """Which arenas the run ran on: train, validation (seed 1 000 000's, the presets were chosen
        on), test (TEST_ARENA_SEED's), or the seed it was given."""
        if self.run.mode == TRAIN:
            return TRAIN
        seed = self.run.arena_seed
        return {EVAL_SEED_OFFSET: VALIDATION_SPLIT, TEST_ARENA_SEED: TEST_SPLIT}.get(seed, f"seed {seed}")

    def write_summary(self, wall_time: float) -> dict[str, Any]:
        """The run's tables as JSON next to its CSV log (what README tables are made from)."""
        summary = {"mode": self.run.mode, "preset": self.learner.cfg.preset if self.learner else self.run.mode,
                   "arena_seed": self.run.arena_seed, "split": self._split, "step_limit": self.run.step_limit,
                   "layout": self.run.layout or (self.learner.cfg.layout if self.run.mode == TRAIN else "")
                   or PAPER_LAYOUT, "shift": self.run.shift,
                   "wall_time_s": wall_time, "robots": len(self.envs), "table2": summarize(self.records),
                   "faults": self.faults}
        if self.run.mode == TRAIN:
            summary["table1"] = table1(self.records, self.run.episodes_per_part)
            if self.validations:
                summary["validation"] = self.validations
                summary["best_validation_part"] = self.best_validation["part"]
        elif self.run.mode == EVAL:
            summary["checkpoint"] = str(self.run.checkpoint or self.files.checkpoint)
        self.files.write_summary(summary)
        return summary


def _validation_score(entry: dict[str, float]) -> tuple[float, float]:
    """Higher is better: success rate first, then fewer steps."""
    return entry["success_rate"], -entry["average_steps"]

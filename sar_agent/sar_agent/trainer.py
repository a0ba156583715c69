"""The paper's protocol as one readable loop: train, evaluate or act at random (pure, no ROS).

The trainer only needs an env with the Gymnasium API plus ``step_async`` / ``step_wait``; it works
the same on ``DirectEnv`` (in-process) and ``RosEnv`` (over the simulator's topics).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections import deque
from collections.abc import Callable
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
from sar_agent.task import stalled
from sar_sim.randomization import SHIFTS

TRAIN, EVAL, RANDOM = "train", "eval", "random"
VALIDATE = "validate"  # the mode of validation episodes inside a training run
CHECKPOINT_NAME = "checkpoint.pt"
BEST_NAME = "best.pt"  # the weights that did best in validation (DQNConfig.validation_episodes)
EVAL_SEED_OFFSET = 1_000_000  # evaluation arenas come from a seed training never uses
VALIDATION_SEED_OFFSET = 2_000_000  # nor evaluation
EVAL_STEP_LIMIT = 400  # the paper's evaluation episodes
# Wall s between two attempts to run a broken episode again: doubling from the first to the longest.
RECONNECT_FIRST_PAUSE_SEC, RECONNECT_LONGEST_PAUSE_SEC = 1.0, 30.0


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
    shift: str = ""  # eval / random: the simulator's evaluation shift (sar_sim.randomization.SHIFTS); '' = none
    reconnect_timeout: float = 600.0  # wall s a run waits for a lost simulator (then it fails, resumable)
    # eval / random: an evaluation started again with the same launch_id (a supervisor's restart of
    # a dead agent) resumes where it stopped; '' = always from its first episode. Training always resumes.
    launch_id: str = ""

    def __post_init__(self) -> None:
        if self.mode not in (TRAIN, EVAL, RANDOM):
            raise ValueError(f"mode must be one of train, eval, random; got '{self.mode}'")
        if self.shift and (self.mode == TRAIN or self.shift not in SHIFTS):
            raise ValueError(f"shift must be '' or, in eval and random mode, one of {', '.join(SHIFTS)}; "
                             f"got '{self.shift}' in {self.mode} mode")
        if self.episodes < 0 or self.eval_episodes < 0 or self.episodes_per_part <= 0 or self.max_steps < 0:
            raise ValueError("episode counts and max_steps must be non-negative (episodes_per_part positive)")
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
        """Names this invocation's logs and bag: train, eval_40, eval_40_eps0.05, random_40.

        Evaluating weights other than the run's checkpoint.pt adds their name (eval_40_best), and a
        shift its own (eval_40_dim_light).
        """
        if self.mode == TRAIN:
            return TRAIN
        stem = f"{self.mode}_{self.eval_episodes}"
        if self.mode == EVAL and self.checkpoint is not None and self.checkpoint.stem != Path(CHECKPOINT_NAME).stem:
            stem += f"_{self.checkpoint.stem}"
        if self.mode == EVAL and self.eval_epsilon > 0:
            stem += f"_eps{self.eval_epsilon:g}"
        return f"{stem}_{self.shift}" if self.shift else stem

    @property
    def arena_seed(self) -> int:
        if self.mode == TRAIN:
            return self.seed
        return self.eval_seed if self.eval_seed >= 0 else self.seed + EVAL_SEED_OFFSET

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

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> EpisodeRecord:
        """From ``asdict`` (a checkpoint's records); fields it no longer has are dropped (timed_out:
        an episode the world broke off is now run again instead of being recorded short)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in row.items() if k in known})


class RunHooks(Protocol):
    def on_run_start(self, mode: str, first_episode: int) -> None: ...  # after resuming (0: a fresh run)
    def on_episode_start(self, mode: str, episode: int) -> None: ...  # before the env resets
    def on_step(self, record: StepRecord) -> None: ...
    def on_episode_end(self, record: EpisodeRecord) -> None: ...
    def on_episode_broken(self, mode: str, episode: int) -> None: ...  # the world was lost: it runs again


class NoHooks:
    def on_run_start(self, mode: str, first_episode: int) -> None:
        pass

    def on_episode_start(self, mode: str, episode: int) -> None:
        pass

    def on_episode_broken(self, mode: str, episode: int) -> None:
        pass

    def on_step(self, record: StepRecord) -> None:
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


def format_episode(record: EpisodeRecord, total: int, eta_seconds: float) -> str:
    """One log line per episode: part, episode, epsilon, steps, success, return, loss, speed, ETA."""
    return (f"[{record.mode}] part {record.part + 1} ep {record.episode + 1:4d}/{total} "
            f"eps {record.epsilon:.2f} steps {record.steps:4d} success {int(record.success)} "
            f"return {record.episode_return:8.2f} loss {record.loss:8.4f} "
            f"{record.steps_per_second:6.1f} steps/s ETA {eta_seconds / 60:5.1f} min")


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

    def save(self, learner: DQNLearner, records: list[EpisodeRecord], next_episode: int,
             selection: ModelSelection, faults: dict[str, list[Any]], replay_changed: bool = True) -> None:
        """The checkpoint, after the replay journal: a crash in between leaves a journal segment the
        checkpoint does not reference, which restore ignores. ``replay_changed=False`` after a
        validation, which stores nothing."""
        if replay_changed:
            self.journal.flush(learner.replay, next_episode - 1)
        save_checkpoint(self.checkpoint, {
            "learner": learner.state_dict(include_replay_storage=False),
            "records": [asdict(r) for r in records], "next_episode": next_episode,
            "validation_records": [asdict(r) for r in selection.records],
            "validations": selection.validations, "faults": faults})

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


@dataclass
class Runner:
    """Runs one mode of the protocol on an env: the episode loop; resumable in train mode.

    An episode the world breaks off (``SimulatorLost``: the simulator died, restarted or went
    silent) leaves nothing behind: the learner goes back to the state it began the episode with
    (in training: the last checkpoint, exactly what a restarted agent resumes from), and the
    episode runs again from its start once the simulator is back.
    """

    env: Any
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
        self.files = RunFiles(self.run)
        self.selection = ModelSelection(self.dqn, self.run)
        self.learner = DQNLearner(self.dqn) if self.run.mode != RANDOM else None
        self._random_actions = np.random.default_rng(np.random.SeedSequence([self.run.seed, 7]))
        self.next_episode = 0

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

    def _resume_evaluation(self) -> None:
        """eval / random started again by the same launch (a restarted agent): on from where it stopped."""
        progress = self.files.load_progress(self.run.launch_id)
        if progress is None:
            return
        self.records = [EpisodeRecord.from_dict(row) for row in progress["records"]]
        self.next_episode = len(self.records)
        self.faults = progress["faults"]
        self._set_generators(progress["generators"])
        self.log(f"resumed {self.log_stem} at episode {self.next_episode} ({self.files.progress.name})")

    # --- the loop -------------------------------------------------------------------------
    def execute(self) -> list[EpisodeRecord]:
        self.prepare()
        self.hooks.on_run_start(self.run.mode, self.next_episode)
        total, started = self.run.episode_count, time.perf_counter()
        done_at_start = self.next_episode
        while not self.should_stop() and self._validate_if_due() and self.next_episode < total:
            record = self._whole_episode(self.next_episode, self.run.mode, self._epsilon(self.next_episode),
                                         self.run.arena_seed, self.run.step_limit)
            if record is None:
                break
            self.records.append(record)
            self.next_episode += 1
            self._persist()
            self.hooks.on_episode_end(record)
            done = self.next_episode - done_at_start
            eta = (time.perf_counter() - started) / done * (total - self.next_episode)
            self.log(format_episode(record, total, eta))
        if self.complete:
            self.write_summary(sum(r.wall_time for r in self.records))
        return self.records

    @property
    def complete(self) -> bool:
        """Every episode of the run done, and every validation due (a stop can come before either)."""
        return self.next_episode >= self.run.episode_count and self.selection.due(self.next_episode) is None

    # --- a lost world ----------------------------------------------------------------------
    def _whole_episode(self, episode: int, mode: str, epsilon: float, arena_seed: int, step_limit: int,
                       part: int | None = None) -> EpisodeRecord | None:
        """One episode, run again from its start for as long as the world breaks it off (up to
        reconnect_timeout); None when the run is asked to stop while it waits."""
        lost: SimulatorLost | None = None
        lost_since, pause = 0.0, RECONNECT_FIRST_PAUSE_SEC
        while True:
            generators = self._generators()
            try:
                record = self._run_episode(episode, mode, epsilon, arena_seed, step_limit, part)
                break
            except SimulatorLost as error:
                self.hooks.on_episode_broken(mode, episode)
                self._rewind(mode, generators)
                if lost is None:
                    lost, lost_since = error, time.monotonic()
                    self.log(f"[{mode}] episode {episode + 1} broken off: {error}. Waiting up to "
                             f"{self.run.reconnect_timeout:.0f} s for the simulator (its reset service and "
                             "observations); the episode then runs again from its start")
                if time.monotonic() - lost_since > self.run.reconnect_timeout:
                    raise TimeoutError(f"the simulator did not come back within {self.run.reconnect_timeout:.0f} s "
                                       f"({lost}); start the run again once it runs: it resumes from its last "
                                       "checkpoint") from error
                if not self._pause(pause):
                    return None
                pause = min(2.0 * pause, RECONNECT_LONGEST_PAUSE_SEC)
                if hasattr(self.env, "reconnect"):
                    self.env.reconnect()
        if lost is not None:
            waited = time.monotonic() - lost_since
            self.faults["interruptions"].append({"mode": mode, "episode": episode, "reason": str(lost),
                                                 "lost_s": round(waited, 3)})
            self.log(f"[{mode}] simulator back after {waited:.1f} s: episode {episode + 1} ran again from its start")
        return record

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
        """Back to the state the broken episode began with: a training episode to the last
        checkpoint (written after every episode), any other to its generators."""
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
        return 1.0 if self.run.mode == RANDOM else self.run.eval_epsilon

    def _stamp(self, info: dict[str, Any]) -> int:
        """Sim time of the env's latest observation (an env attribute: info must not depend on history)."""
        return int(getattr(self.env, "stamp_ns", info.get("stamp_ns", 0)))

    def _act(self, obs: np.ndarray, epsilon: float) -> tuple[int, list[float]]:
        if self.learner is None:
            return int(self._random_actions.integers(self.env.action_space.n)), []
        action, q_values = self.learner.act(obs, epsilon)
        return action, [float(q) for q in q_values]

    def _run_episode(self, episode: int, mode: str, epsilon: float, arena_seed: int, step_limit: int,
                     part: int | None = None) -> EpisodeRecord:
        training = mode == TRAIN
        options = {"arena_seed": arena_seed, "arena_index": episode, "max_steps": step_limit,
                   # Training episodes are randomized as the learner's preset says; the others as the
                   # simulator itself is set up ('' : nominal unless its randomize.* say otherwise).
                   "randomization": self.learner.cfg.randomization if training else "",
                   "shift": self.run.shift if mode in (EVAL, RANDOM) else ""}
        self.hooks.on_episode_start(mode, episode)  # first, so a recorder sees the reset too
        obs, info = self.env.reset(options=options)
        frames = FrameStack(self.learner.cfg.frame_stack if self.learner else 1)
        obs = frames.reset(obs)
        started, losses = time.perf_counter(), []
        episode_return, steps, success = 0.0, 0, False
        distance = float(info.get("distance", math.nan))
        pose = info.get("pose")
        action, q_values = self._act(obs, epsilon)
        unfinished: _Transition | None = None
        while True:
            self.env.step_async(action)
            # While the simulator (another process, under ROS) moves the robot: store the previous
            # step and learn. Same order of replay writes, updates and RNG draws as storing it
            # before acting, so results do not depend on it; only the waiting overlaps.
            if unfinished is not None:
                self._finish(unfinished, training)
                unfinished = None
            loss = self.learner.train_step_if_due() if training else None
            if loss is not None:
                losses.append(loss)
            next_obs, reward, terminated, truncated, info = self.env.step_wait()
            next_obs = frames.push(next_obs)
            steps += 1
            episode_return += reward
            distance = float(info.get("distance", math.nan))
            next_pose = info.get("pose")
            transition = _Transition(obs, action, float(reward), next_obs, terminated, truncated,
                                     StepRecord(mode, episode, steps, action, float(reward), epsilon, q_values,
                                                distance, self._stamp(info)),
                                     pose is not None and next_pose is not None and stalled(pose, next_pose))
            pose = next_pose
            if terminated or truncated:
                self._finish(transition, training)
                success = bool(terminated)
                break
            obs = next_obs
            action, q_values = self._act(obs, epsilon)  # the next command goes out before the bookkeeping
            unfinished = transition
        if training:  # a background update (async_update) lands inside its episode, before the checkpoint
            last_loss = self.learner.settle()
            if last_loss is not None:
                losses.append(last_loss)
        wall = time.perf_counter() - started
        return EpisodeRecord(mode, episode // self.run.episodes_per_part if part is None else part, episode,
                             steps, success, float(episode_return), epsilon,
                             float(np.mean(losses)) if losses else math.nan, arena_seed, episode,
                             steps / wall if wall > 0 else 0.0, wall, distance, options["shift"])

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
            record = self._whole_episode(index, VALIDATE, 0.0, self.run.validation_seed,
                                         self.run.max_steps or EVAL_STEP_LIMIT, part=part - 1)
            if record is None:
                return None
            records.append(record)
            self.hooks.on_episode_end(record)
            self.log(format_episode(record, count, (time.perf_counter() - started) / (index + 1) * (count - index - 1)))
        return records

    def _finish(self, transition: _Transition, training: bool) -> None:
        """Replay (when training) and the step hooks (live state, recorder) for one finished step."""
        if training:
            self.learner.observe(transition.obs, transition.action, transition.reward, transition.next_obs,
                                 transition.terminated, transition.truncated, transition.stalled)
        self.hooks.on_step(transition.record)

    # --- persistence ----------------------------------------------------------------------
    def _persist(self, replay_changed: bool = True) -> None:
        if self.run.mode == TRAIN:
            self.files.save(self.learner, self.records, self.next_episode, self.selection, self.faults,
                            replay_changed)
        elif self.run.launch_id:
            self.files.save_progress({"launch_id": self.run.launch_id, "records": [asdict(r) for r in self.records],
                                      "faults": self.faults, "generators": self._generators()})
        self.files.write_log(self.records)

    def write_summary(self, wall_time: float) -> dict[str, Any]:
        """The run's tables as JSON next to its CSV log (what README tables are made from)."""
        summary = {"mode": self.run.mode, "preset": self.learner.cfg.preset if self.learner else "random",
                   "arena_seed": self.run.arena_seed, "step_limit": self.run.step_limit, "shift": self.run.shift,
                   "wall_time_s": wall_time, "table2": summarize(self.records), "faults": self.faults}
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

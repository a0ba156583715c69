"""The protocol loop on DirectEnv with tiny configs: logs, schedule, eval/random modes, tables (no ROS)."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from launch_scripts.experiments import aux_probe, eval_noise, failure_modes
from launch_scripts.experiments.failures import MODES, REACHED
from sar_agent.checkpoint import load_checkpoint
from sar_agent.dqn import epsilon_at
from sar_agent.env_contract import RescueEnv
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.tables import markdown, rate, summarize, table1, table2, table2_cells
from sar_agent.task import victim_targets
from sar_agent.trainer import (
    CHECKPOINT_NAME,
    EVAL_SEED_OFFSET,
    TEST_ARENA_SEED,
    EpisodeRecord,
    RunConfig,
    RunHooks,
    Runner,
    StepRecord,
)

from configs import config_named
from scripts import load_script

EPISODES, PER_PART, MAX_STEPS = 6, 4, 25
COMPARED = ("mode", "part", "episode", "steps", "success", "episode_return", "epsilon", "loss", "arena_seed",
            "arena_index", "final_distance")


def tiny_dqn(preset: str = "paper", **overrides: Any):
    """A small config of a preset or an experiment."""
    settings = dict(learning_starts=20, buffer_size=500, batch_size=8, target_update_interval=50,
                    episodes_per_part=PER_PART, epsilon_decay_episodes=2)
    return config_named(preset, **{**settings, **overrides})


def train_run(output_dir: Path, episodes: int = EPISODES) -> RunConfig:
    return RunConfig(episodes=episodes, episodes_per_part=PER_PART, max_steps=MAX_STEPS, output_dir=output_dir)


class StepLog(RunHooks):
    def __init__(self) -> None:
        self.steps: list[StepRecord] = []
        self.starts: list[tuple[str, int]] = []

    def on_episode_start(self, mode: str, episode: int, *_info: Any) -> None:
        self.starts.append((mode, episode))

    def on_step(self, record: StepRecord) -> None:
        self.steps.append(record)


class SpyEnv(DirectEnv):
    """DirectEnv that remembers the options of every reset; ``cap`` shortens episodes behind the trainer."""

    def __init__(self, cap: int | None = None) -> None:
        super().__init__()
        self.cap = cap
        self.options_seen: list[dict] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.options_seen.append(dict(options or {}))
        if self.cap is not None and options:
            options = {**options, "max_steps": min(self.cap, int(options.get("max_steps", self.cap)))}
        return super().reset(seed=seed, options=options)


def comparable(records: list[EpisodeRecord]) -> list[tuple]:
    return [tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in
                  (getattr(r, name) for name in COMPARED)) for r in records]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("train")
    env, hooks, lines = DirectEnv(), StepLog(), []
    runner = Runner(env, train_run(out), tiny_dqn(), hooks=hooks, log=lines.append)
    records = runner.execute()
    env.close()
    return {"out": out, "runner": runner, "records": records, "hooks": hooks, "lines": lines}


# --- training ---------------------------------------------------------------------------------
def test_training_writes_checkpoint_log_and_summary(trained: dict[str, Any]) -> None:
    out: Path = trained["out"]
    assert (out / CHECKPOINT_NAME).is_file()
    assert (out / "replay").is_dir()
    with (out / "episodes.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == EPISODES
    assert [int(r["episode"]) for r in rows] == list(range(EPISODES))
    assert [int(r["part"]) for r in rows] == [e // PER_PART for e in range(EPISODES)]
    assert [int(r["arena_index"]) for r in rows] == list(range(EPISODES))
    assert {r["arena_seed"] for r in rows} == {"0"}
    assert all(1 <= int(r["steps"]) <= MAX_STEPS for r in rows)
    summary = json.loads((out / "episodes_summary.json").read_text())
    assert summary["mode"] == "train" and summary["preset"] == "paper"
    assert summary["step_limit"] == MAX_STEPS and summary["arena_seed"] == 0
    assert summary["table2"]["episodes"] == EPISODES
    assert [part["part"] for part in summary["table1"]] == [1, 2]  # as the paper numbers its parts
    assert [part["episodes"] for part in summary["table1"]] == [PER_PART, EPISODES - PER_PART]
    assert [part["first_episode"] for part in summary["table1"]] == [0, PER_PART]


def test_csv_matches_the_records(trained: dict[str, Any]) -> None:
    with (trained["out"] / "episodes.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    for row, record in zip(rows, trained["records"], strict=True):
        assert int(row["steps"]) == record.steps
        assert row["success"] == str(record.success)
        assert float(row["episode_return"]) == record.episode_return
        assert float(row["epsilon"]) == record.epsilon
        assert (math.isnan(record.loss) and row["loss"] == "nan") or float(row["loss"]) == record.loss


def test_epsilon_follows_the_part_schedule(trained: dict[str, Any]) -> None:
    epsilons = [r.epsilon for r in trained["records"]]
    assert epsilons == pytest.approx([1.0, 0.55, 0.1, 0.1, 1.0, 0.55])
    assert epsilons == [epsilon_at(e, tiny_dqn()) for e in range(EPISODES)]
    # Every step of an episode uses that episode's epsilon.
    for step in trained["hooks"].steps:
        assert step.epsilon == epsilons[step.episode]


def test_learning_happens_after_learning_starts(trained: dict[str, Any]) -> None:
    records, learner = trained["records"], trained["runner"].learner
    total = sum(r.steps for r in records)
    assert learner.env_steps == total
    assert len(learner.replay) == total
    # One update per 4 env steps from env step 20 on (the update runs while the env steps).
    assert learner.gradient_steps == sum(1 for n in range(total) if n >= 20 and n % 4 == 0)
    start = 0
    for r in records:
        learned = any(n >= 20 and n % 4 == 0 for n in range(start, start + r.steps))
        assert math.isfinite(r.loss) == learned, r.episode
        start += r.steps


def test_step_records_and_returns_add_up(trained: dict[str, Any]) -> None:
    hooks, records = trained["hooks"], trained["records"]
    for record in records:
        steps = [s for s in hooks.steps if s.episode == record.episode]
        assert [s.step for s in steps] == list(range(1, record.steps + 1))
        assert sum(s.reward for s in steps) == pytest.approx(record.episode_return)
        assert all(len(s.q_values) == 5 for s in steps)
        assert steps[-1].distance == record.final_distance
    stamps = [s.stamp_ns for s in hooks.steps]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # sim time, monotonic
    assert hooks.starts == [("train", e) for e in range(EPISODES)]


def test_one_log_line_per_episode(trained: dict[str, Any]) -> None:
    episode_lines = [line for line in trained["lines"] if line.startswith("[train]")]
    assert len(episode_lines) == EPISODES
    first = trained["records"][0]
    assert episode_lines[0].startswith(f"[train] part 1 ep    1/6 eps 1.00 steps {first.steps:4d} ")
    assert episode_lines[4].startswith("[train] part 2 ep    5/6 eps 1.00 ")


def test_checkpoint_holds_the_learner_and_records(trained: dict[str, Any]) -> None:
    payload = load_checkpoint(trained["out"] / CHECKPOINT_NAME)
    assert payload["next_episode"] == EPISODES
    assert len(payload["records"]) == EPISODES
    online = trained["runner"].learner.online.state_dict()
    for name, tensor in payload["learner"]["online"].items():
        assert torch.equal(tensor, online[name]), name


def test_finished_run_is_not_trained_again(trained: dict[str, Any]) -> None:
    env, lines = DirectEnv(), []
    try:
        runner = Runner(env, train_run(trained["out"]), tiny_dqn(), log=lines.append)
        records = runner.execute()
    finally:
        env.close()
    assert comparable(records) == comparable(trained["records"])
    assert any(line.startswith("resumed from") for line in lines)
    assert not any(line.startswith("[train]") for line in lines)


def test_graceful_stop_then_resume_equals_uninterrupted(trained: dict[str, Any], tmp_path: Path) -> None:
    env = DirectEnv()
    try:
        first = Runner(env, train_run(tmp_path), tiny_dqn(), log=lambda _line: None)
        first.should_stop = lambda: first.next_episode >= 2
        assert len(first.execute()) == 2
        assert not (tmp_path / "episodes_summary.json").exists()  # only a finished run is summarised
        leftover = tmp_path / ".checkpoint.pt.killed.tmp"  # as a save killed mid-way leaves it
        leftover.write_bytes(b"half a checkpoint")
        lines: list[str] = []
        second = Runner(env, train_run(tmp_path), tiny_dqn(), log=lines.append)
        records = second.execute()
    finally:
        env.close()
    assert not leftover.exists() and any("removed .checkpoint.pt.killed.tmp" in line for line in lines)
    assert comparable(records) == comparable(trained["records"])
    final = trained["runner"].learner.online.state_dict()
    for name, tensor in second.learner.online.state_dict().items():
        assert torch.equal(tensor, final[name]), name


# --- evaluation and random -------------------------------------------------------------------
def test_eval_loads_the_checkpoint_and_acts_greedily(trained: dict[str, Any]) -> None:
    out: Path = trained["out"]
    env, hooks = SpyEnv(), StepLog()
    run = RunConfig(mode="eval", eval_episodes=2, max_steps=MAX_STEPS, output_dir=out)
    try:
        # A different learner config on purpose: evaluation must use the checkpoint's network.
        runner = Runner(env, run, tiny_dqn("strong"), hooks=hooks, log=lambda _line: None)
        records = runner.execute()
    finally:
        env.close()
    assert runner.learner.cfg == tiny_dqn()
    saved = load_checkpoint(out / CHECKPOINT_NAME)["learner"]["online"]
    for name, tensor in runner.learner.online.state_dict().items():
        assert torch.equal(tensor, saved[name]), name
    assert [r.mode for r in records] == ["eval", "eval"]
    assert [r.epsilon for r in records] == [0.0, 0.0]
    assert [(r.arena_seed, r.arena_index) for r in records] == [(EVAL_SEED_OFFSET, 0), (EVAL_SEED_OFFSET, 1)]
    assert [o["max_steps"] for o in env.options_seen] == [MAX_STEPS, MAX_STEPS]
    assert [o["arena_seed"] for o in env.options_seen] == [EVAL_SEED_OFFSET] * 2
    for step in hooks.steps:
        assert step.action == int(np.argmax(step.q_values))  # greedy
    assert all(r.steps <= MAX_STEPS for r in records)
    assert (out / "eval_2.csv").is_file()
    summary = json.loads((out / "eval_2_summary.json").read_text())
    assert summary["mode"] == "eval" and summary["arena_seed"] == EVAL_SEED_OFFSET
    assert summary["table2"]["episodes"] == 2 and "table1" not in summary
    # Evaluation leaves the training run alone.
    assert load_checkpoint(out / CHECKPOINT_NAME)["next_episode"] == EPISODES


def test_failure_modes_script_replays_a_checkpoint(trained: dict[str, Any], capsys: pytest.CaptureFixture) -> None:
    """launch_scripts.experiments.failure_modes: one greedy in-process episode, its ending and its stuck steps."""
    assert failure_modes.main([str(trained["out"]), "--episodes", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    mode, steps, stalled_steps = re.fullmatch(r"arena   0: (\w+) +steps +(\d+) stalled +(\d+) final distance .* m",
                                              lines[0]).groups()
    assert mode in MODES and 0 <= int(stalled_steps) <= int(steps) <= 400
    assert lines[-1] == (f"success rate {100.0 if mode == REACHED else 0.0:.1f}%; stalled steps {stalled_steps} of "
                         f"{steps} ({int(stalled_steps) / int(steps):.1%})")


def test_eval_noise_script_replicates_one_evaluation(trained: dict[str, Any], capsys: pytest.CaptureFixture) -> None:
    """launch_scripts.experiments.eval_noise: an exact and a perturbed greedy replica of one arena, and its summary."""
    assert eval_noise.main([str(trained["out"]), "--episodes", "1", "--replicas", "2", "--wheel-noise", "0.01"]) == 0
    lines = capsys.readouterr().out.splitlines()
    replicas = [re.fullmatch(rf"replica {r}( \(exact\))?: (\d)/1 = .*%, average steps (\d+)\.00", lines[1 + r])
                for r in (0, 1)]
    exact, perturbed = (int(m.group(2)) for m in replicas)
    steps = [int(m.group(3)) for m in replicas]
    assert lines[3] == f"per arena, replicas that reached the victim (of 2): {exact + perturbed}"
    assert lines[4].endswith(f"arenas the replicas disagree on: {int(exact != perturbed)} of 1")
    assert lines[5].startswith("standard error of one 1-arena greedy rate from the perturbations alone: ")
    assert lines[6] == (f"average steps: mean over replicas {sum(steps) / 2:.2f}, per replica "
                        f"{min(steps):.2f}-{max(steps):.2f}")
    with pytest.raises(SystemExit):
        eval_noise.main([str(trained["out"]), "--replicas", "1"])  # nothing to compare with


def test_eval_defaults_to_400_steps_and_offset_seed(trained: dict[str, Any], tmp_path: Path) -> None:
    env = SpyEnv(cap=3)  # the env is told 400; the spy keeps the test short
    run = RunConfig(mode="eval", eval_episodes=1, seed=5, output_dir=tmp_path,
                    checkpoint=trained["out"] / CHECKPOINT_NAME)
    assert run.step_limit == 400 and run.arena_seed == 5 + EVAL_SEED_OFFSET
    try:
        records = Runner(env, run, tiny_dqn(), log=lambda _line: None).execute()
    finally:
        env.close()
    assert env.options_seen == [{"arena_seed": 5 + EVAL_SEED_OFFSET, "arena_index": 0, "max_steps": 400,
                                 "layout": "", "randomization": "", "shift": ""}]
    assert records[0].arena_seed == 5 + EVAL_SEED_OFFSET
    assert json.loads((tmp_path / "eval_1_summary.json").read_text())["step_limit"] == 400


def test_explicit_eval_seed_and_training_limits() -> None:
    assert RunConfig(mode="eval", eval_seed=42).arena_seed == 42
    assert RunConfig(mode="train").step_limit == 1000
    assert RunConfig(mode="random").step_limit == 400
    assert RunConfig(mode="eval", max_steps=30).step_limit == 30
    for bad in ({"mode": "play"}, {"episodes": -1}, {"episodes_per_part": 0}, {"eval_epsilon": 1.5},
                {"max_steps": -1}):
        with pytest.raises(ValueError):
            RunConfig(**bad)


def test_eval_without_checkpoint_fails_clearly(tmp_path: Path) -> None:
    env = DirectEnv()
    try:
        runner = Runner(env, RunConfig(mode="eval", eval_episodes=1, output_dir=tmp_path), tiny_dqn(),
                        log=lambda _line: None)
        with pytest.raises(FileNotFoundError):
            runner.execute()
    finally:
        env.close()


def test_random_mode_needs_no_checkpoint(tmp_path: Path) -> None:
    env = SpyEnv()
    run = RunConfig(mode="random", eval_episodes=2, max_steps=10, output_dir=tmp_path)
    try:
        runner = Runner(env, run, tiny_dqn(), log=lambda _line: None)
        records = runner.execute()
    finally:
        env.close()
    assert runner.learner is None
    assert len(records) == 2 and all(r.mode == "random" and r.epsilon == 1.0 for r in records)
    assert all(r.steps <= 10 for r in records)
    assert [o["arena_seed"] for o in env.options_seen] == [EVAL_SEED_OFFSET] * 2
    assert not (tmp_path / CHECKPOINT_NAME).exists()
    assert (tmp_path / "random_2.csv").is_file()
    assert json.loads((tmp_path / "random_2_summary.json").read_text())["preset"] == "random"


def test_an_episode_is_done_inside_its_round_and_saved_once_the_runs_files_hold_it(tmp_path: Path) -> None:
    log, calls = tmp_path / "random_2.csv", []

    def logged() -> int:
        return len(log.read_text().splitlines()) - 1 if log.exists() else 0

    class Order(RunHooks):
        def on_episode_done(self, record: EpisodeRecord) -> None:
            calls.append(("done", record.episode, logged()))

        def on_episode_saved(self, record: EpisodeRecord) -> None:
            calls.append(("saved", record.episode, logged()))

    env = DirectEnv()
    try:
        Runner(env, RunConfig(mode="random", eval_episodes=2, max_steps=5, output_dir=tmp_path), tiny_dqn(),
               hooks=Order(), log=lambda _line: None).execute()
    finally:
        env.close()
    assert calls == [("done", 0, 0), ("saved", 0, 1), ("done", 1, 1), ("saved", 1, 2)]


# --- a stand-in env -----------------------------------------------------------------------------
class ScriptedEnv(RescueEnv):
    """A stand-in for RosEnv: distinct images per step, a fixed reward, episodes of max_steps."""

    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(5)
        self.episode, self.steps, self.max_steps = -1, 0, 0

    def _image(self) -> np.ndarray:
        rng = np.random.default_rng([self.episode, self.steps])
        return rng.integers(0, 200, size=(39, 52, 3), dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.episode, self.steps = int(options["arena_index"]), 0
        self.max_steps = int(options["max_steps"])
        return self._image(), {"distance": 1.0, "stamp_ns": 0}

    def step_async(self, action: int) -> None:
        self.pending = action

    def step_wait(self):
        self.steps += 1
        return self._image(), 0.5, False, self.steps >= self.max_steps, {"distance": 1.0 - 0.005 * self.steps}


# --- stalls -------------------------------------------------------------------------------------
class StuckEveryOtherStepEnv(ScriptedEnv):
    """Moves 5 cm on odd steps and stays put on even ones; the pose is in info, as from both envs."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        return obs, {**info, "pose": (0.0, 0.0, 0.0)}

    def step_wait(self):
        obs, reward, terminated, truncated, info = super().step_wait()
        x = 0.05 * ((self.steps + 1) // 2)
        return obs, reward, terminated, truncated, {**info, "pose": (x, 0.0, 0.0)}


def test_runner_charges_the_stall_penalty_on_steps_the_pose_did_not_change(tmp_path: Path) -> None:
    env = StuckEveryOtherStepEnv()
    run = RunConfig(episodes=1, episodes_per_part=PER_PART, max_steps=6, output_dir=tmp_path)
    runner = Runner(env, run, tiny_dqn("paper", stall_penalty=2.0, learning_starts=100), log=lambda _line: None)
    records = runner.execute()
    replay = runner.learner.replay
    # Each step earns 0.5 (eq. 3 from the env); steps 2, 4, 6 left the pose unchanged: 0.5 - 2.
    assert [float(r) for r in replay.rewards[:len(replay)]] == [0.5, -1.5, 0.5, -1.5, 0.5, -1.5]
    assert records[0].episode_return == pytest.approx(6 * 0.5)  # logs keep the paper's reward


class VictimInInfoEnv(StuckEveryOtherStepEnv):
    """Reports the victim's position too, as DirectEnv and RosEnv do (ground truth)."""

    VICTIM = (1.0, 0.5)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        return obs, {**info, "victim": self.VICTIM}

    def step_wait(self):
        obs, reward, terminated, truncated, info = super().step_wait()
        return obs, reward, terminated, truncated, {**info, "victim": self.VICTIM}


def test_runner_stores_where_the_victim_was_at_each_observation_for_an_aux_head(tmp_path: Path) -> None:
    run = RunConfig(episodes=1, episodes_per_part=PER_PART, max_steps=6, output_dir=tmp_path)
    runner = Runner(VictimInInfoEnv(), run, tiny_dqn("strong_aux", learning_starts=100), log=lambda _line: None)
    runner.execute()
    replay = runner.learner.replay
    poses = [(0.05 * ((step + 1) // 2), 0.0, 0.0) for step in range(6)]  # the pose at each step's observation
    expected = np.array([victim_targets(pose, VictimInInfoEnv.VICTIM) for pose in poses], dtype=np.float32)
    np.testing.assert_array_equal(replay.aux_targets[:len(replay)], expected)
    plain = Runner(VictimInInfoEnv(), RunConfig(episodes=1, episodes_per_part=PER_PART, max_steps=6,
                                                output_dir=tmp_path / "plain"),
                   tiny_dqn("strong", learning_starts=100), log=lambda _line: None)
    plain.execute()
    assert plain.learner.replay.aux_size == 0


# --- tables ----------------------------------------------------------------------------------
def record(episode: int, steps: int, success: bool, mode: str = "train", shift: str = "") -> EpisodeRecord:
    return EpisodeRecord(mode, episode // 2, episode, steps, success, 0.0, 1.0, math.nan, 0, episode, 0.0,
                         0.0, 0.0, shift=shift)


def test_summaries_are_the_papers_tables() -> None:
    records = [record(0, 100, False), record(1, 30, True), record(2, 50, True), record(3, 400, False)]
    assert summarize(records) == {"episodes": 4, "successes": 2, "success_rate": 0.5, "average_steps": 145.0,
                                  "average_steps_successes": 40.0, "minimum_steps": 30}
    rows = table1(records, 2)
    assert [(p["part"], p["first_episode"], p["last_episode"], p["success_rate"], p["minimum_steps"])
            for p in rows] == [(1, 0, 1, 0.5, 30), (2, 2, 3, 0.5, 50)]
    assert summarize([])["success_rate"] is None
    assert summarize([record(0, 10, False)])["minimum_steps"] is None  # JSON null, not NaN


def test_table2_has_a_row_per_mode_and_shift_and_rates_take_their_decimal() -> None:
    records = [record(k, 10 + k, k % 2 == 0, "eval", shift) for shift in ("", "hires") for k in range(4)]
    records += [record(0, 400, False, "random")]
    rows = table2(records)
    assert [(r["mode"], r["shift"], r["successes"]) for r in rows] == [("eval", "", 2), ("eval", "hires", 2),
                                                                       ("random", "", 0)]
    assert (rate(17 / 40), rate(0.5), rate(None)) == ("42.5 %", "50 %", "-")
    head, body = table2_cells(rows)
    assert head[:2] == ["mode", "shift"] and body[0][:4] == ["eval", "nominal", "4", "50 %"]
    assert markdown(head, body)[1] == "|---|---|---|---|---|---|---|"


def test_frame_stack_keeps_the_last_frames_along_channels() -> None:
    from sar_agent.trainer import FrameStack

    first, second, third = (np.full((2, 3, 3), value, np.uint8) for value in (1, 2, 3))
    stack = FrameStack(2)
    assert stack.reset(first).tolist() == np.concatenate([first, first], axis=2).tolist()
    assert stack.push(second).tolist() == np.concatenate([first, second], axis=2).tolist()
    assert stack.push(third).tolist() == np.concatenate([second, third], axis=2).tolist()
    assert FrameStack(1).reset(first) is first  # single frame: the paper's input, no copy


def test_stacked_preset_trains_and_evaluates_on_directenv(tmp_path: Path) -> None:
    config = config_named("strong_stacked", learning_starts=20, buffer_size=200, batch_size=8,
                         episodes_per_part=4, epsilon_decay_episodes=2)
    Runner(DirectEnv(), RunConfig(episodes=2, episodes_per_part=4, max_steps=25, output_dir=tmp_path),
           config, log=lambda _line: None).execute()
    assert Runner(DirectEnv(), RunConfig(mode="eval", eval_episodes=1, max_steps=10, output_dir=tmp_path),
                  config, log=lambda _line: None).execute()[0].steps == 10


def test_a_recurrent_learner_resumes_between_episodes_exactly_on_directenv(tmp_path: Path) -> None:
    """The state starts from zero with every episode: a run resumed from its checkpoint (whose learner
    has never seen the earlier episodes) continues as the uninterrupted run does."""
    config = tiny_dqn("strong_recurrent", batch_size=4, image_shape=(39, 52, 3))

    def train(output_dir: Path, episodes: int) -> tuple[list[EpisodeRecord], list[tuple[int, list[float]]]]:
        env, hooks = DirectEnv(), StepLog()
        try:
            runner = Runner(env, train_run(output_dir, episodes), config, hooks=hooks, log=lambda _line: None)
            records = runner.execute()
        finally:
            env.close()
        return records, [(step.episode, step.q_values) for step in hooks.steps]

    uninterrupted, whole_steps = train(tmp_path / "whole", 5)
    train(tmp_path / "resumed", 3)
    resumed, resumed_steps = train(tmp_path / "resumed", 5)
    assert comparable(resumed) == comparable(uninterrupted)
    # Every Q-value the policy saw: a state carried over from episode 2 would change episode 3's.
    assert resumed_steps == [step for step in whole_steps if step[0] >= 3]
    assert any(not math.isnan(record.loss) for record in uninterrupted)


# --- shifts and randomization -------------------------------------------------------------------
def test_a_shifted_evaluation_is_named_logged_and_summarized_by_its_shift(trained: dict[str, Any],
                                                                          tmp_path: Path) -> None:
    env = SpyEnv(cap=3)
    run = RunConfig(mode="eval", eval_episodes=2, output_dir=tmp_path, checkpoint=trained["out"] / CHECKPOINT_NAME,
                    shift="dim_light")
    assert run.run_stem == "eval_2_dim_light"
    try:
        records = Runner(env, run, tiny_dqn(), log=lambda _line: None).execute()
    finally:
        env.close()
    assert [o["shift"] for o in env.options_seen] == ["dim_light", "dim_light"]
    assert [r.shift for r in records] == ["dim_light", "dim_light"]
    with (tmp_path / "eval_2_dim_light.csv").open() as handle:
        assert [row["shift"] for row in csv.DictReader(handle)] == ["dim_light", "dim_light"]
    assert json.loads((tmp_path / "eval_2_dim_light_summary.json").read_text())["shift"] == "dim_light"


def test_training_episodes_take_the_presets_randomization_and_never_a_shift(tmp_path: Path) -> None:
    env = SpyEnv(cap=3)
    try:
        Runner(env, train_run(tmp_path, episodes=2), tiny_dqn("strong_dr"), log=lambda _line: None).execute()
    finally:
        env.close()
    assert [(o["randomization"], o["shift"]) for o in env.options_seen] == [("train", ""), ("train", "")]


# --- layouts, the test split and the baseline controller -----------------------------------------
def test_a_layout_on_the_test_split_is_named_logged_and_summarized(trained: dict[str, Any], tmp_path: Path) -> None:
    env = SpyEnv(cap=3)
    run = RunConfig(mode="eval", eval_episodes=2, output_dir=tmp_path, checkpoint=trained["out"] / CHECKPOINT_NAME,
                    layout="swapped", shift="grey_walls", split="test")
    assert run.run_stem == "eval_2_test_swapped_grey_walls" and run.arena_seed == TEST_ARENA_SEED
    try:
        records = Runner(env, run, tiny_dqn(), log=lambda _line: None).execute()
    finally:
        env.close()
    assert [(o["arena_seed"], o["layout"], o["shift"]) for o in env.options_seen] == [
        (TEST_ARENA_SEED, "swapped", "grey_walls")] * 2
    assert [(r.layout, r.shift) for r in records] == [("swapped", "grey_walls")] * 2
    with (tmp_path / "eval_2_test_swapped_grey_walls.csv").open() as handle:
        assert [row["layout"] for row in csv.DictReader(handle)] == ["swapped", "swapped"]
    summary = json.loads((tmp_path / "eval_2_test_swapped_grey_walls_summary.json").read_text())
    assert (summary["split"], summary["layout"], summary["arena_seed"]) == ("test", "swapped", TEST_ARENA_SEED)
    # The validation split is the default, and the paper's layout names nothing.
    assert RunConfig(mode="eval", eval_episodes=40, layout="paper").run_stem == "eval_40"
    assert RunConfig(mode="eval", split="test", eval_seed=9).arena_seed == 9


def test_training_episodes_take_the_learners_layout(tmp_path: Path) -> None:
    env = SpyEnv(cap=3)
    try:
        records = Runner(env, train_run(tmp_path, episodes=2), tiny_dqn("strong", layout="anywhere"),
                         log=lambda _line: None).execute()
    finally:
        env.close()
    assert [o["layout"] for o in env.options_seen] == ["anywhere", "anywhere"]
    assert [r.layout for r in records] == ["anywhere", "anywhere"]
    assert json.loads((tmp_path / "episodes_summary.json").read_text())["layout"] == "anywhere"


@pytest.mark.parametrize("fields, message", [({"mode": "train", "layout": "swapped"}, "layout must be"),
                                             ({"mode": "eval", "layout": "middle"}, "layout must be"),
                                             ({"mode": "eval", "split": "dev"}, "split must be")])
def test_a_layout_only_goes_with_evaluation_and_must_exist(fields: dict[str, str], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RunConfig(**fields)


def test_baseline_mode_drives_with_the_controller_and_needs_no_checkpoint(tmp_path: Path) -> None:
    def run_baseline(folder: Path) -> list[EpisodeRecord]:
        env = SpyEnv()
        try:
            runner = Runner(env, RunConfig(mode="baseline", eval_episodes=2, max_steps=15, output_dir=folder,
                                           layout="anywhere"), tiny_dqn(), hooks=hooks, log=lambda _line: None)
            assert runner.learner is None
            return runner.execute()
        finally:
            env.close()

    hooks = StepLog()
    records = run_baseline(tmp_path / "a")
    assert [(r.mode, r.epsilon, r.layout) for r in records] == [("baseline", 0.0, "anywhere")] * 2
    assert all(step.q_values == [] and step.epsilon == 0.0 for step in hooks.steps)
    assert len({step.action for step in hooks.steps}) >= 2  # it steers, not one fixed action
    assert not (tmp_path / "a" / CHECKPOINT_NAME).exists()
    summary = json.loads((tmp_path / "a" / "baseline_2_anywhere_summary.json").read_text())
    assert summary["preset"] == "baseline" and summary["split"] == "validation"
    # A pure function of the frames: the same arenas give the same episodes.
    assert comparable(run_baseline(tmp_path / "b")) == comparable(records)


@pytest.mark.parametrize("mode, shift", [("train", "dim_light"), ("eval", "fog")])
def test_a_shift_only_goes_with_evaluation_and_must_exist(mode: str, shift: str) -> None:
    with pytest.raises(ValueError, match="shift must be"):
        RunConfig(mode=mode, shift=shift)


def test_aux_probe_script_compares_the_head_with_ground_truth(trained: dict[str, Any], tmp_path: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    """launch_scripts.experiments.aux_probe: a run trained with an auxiliary head, probed on one held-out arena."""
    env = DirectEnv()
    try:
        Runner(env, train_run(tmp_path, episodes=2), tiny_dqn("strong_aux"), log=lambda _line: None).execute()
    finally:
        env.close()
    assert aux_probe.main([str(tmp_path), "--episodes", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    steps = int(re.fullmatch(rf"{tmp_path}: (\d+) greedy steps in 1 held-out arenas of seed 1000000", lines[0])[1])
    assert 1 <= steps <= 400
    assert re.fullmatch(r"bearing error \d+\.\d deg \(the mean bearing always: \d+\.\d deg\)", lines[1])
    assert re.fullmatch(r"distance error \d\.\d{3} m \(the mean distance always: \d\.\d{3} m\)", lines[2])
    assert re.fullmatch(r"in the view cone: \d+\.\d% right \(always (yes|no): \d+\.\d%\); victim in the cone at "
                        r"\d+\.\d% of the steps", lines[3])
    with pytest.raises(SystemExit, match="no auxiliary head"):
        aux_probe.main([str(trained["out"]), "--episodes", "1"])


def test_export_policy_script_ships_the_online_weights_and_config(trained: dict[str, Any], tmp_path: Path) -> None:
    export = load_script("export_policy")
    assert export.main([str(trained["out"]), str(tmp_path / "policy"), "--command", "train.sh", "--commit",
                        "abc1234"]) == 0
    shipped = torch.load(tmp_path / "policy" / "policy.pt", map_location="cpu", weights_only=True)
    assert set(shipped) == {"learner", "trained"} and set(shipped["learner"]) == {"config", "online"}
    assert shipped["trained"] == {"command": "train.sh", "seed": 0, "commit": "abc1234", "episodes": EPISODES}
    full = torch.load(trained["out"] / CHECKPOINT_NAME, map_location="cpu", weights_only=True)["learner"]
    assert shipped["learner"]["config"] == full["config"]
    assert all(torch.equal(shipped["learner"]["online"][k], v) for k, v in full["online"].items())
    assert export.main([str(tmp_path / "nothing"), str(tmp_path / "out"), "--command", "x", "--commit", "y"]) == 2
    # A run ships as a product preset only if it was trained with exactly the preset's fields.
    assert export.main([str(trained["out"]), str(tmp_path / "as_paper"), "--command", "x", "--commit", "y",
                        "--preset", "paper"]) == 2
    experiment = {"learner": {"config": {**make_config("strong_nature", seed=3).to_dict(), "preset": "trial"}}}
    shipped_as = export.as_preset(experiment, "strong_nature")["learner"]["config"]
    assert shipped_as == make_config("strong_nature", seed=3).to_dict()


# --- demonstrations from the baseline controller (DQfD) ------------------------------------------
DEMOS, PRETRAIN_STEPS = 2, 6


def demo_dqn() -> Any:
    # strong: two stacked frames (the controller sees the newest alone), async updates, 3-step returns;
    # a buffer the run wraps round past the demonstrations.
    return tiny_dqn("strong", demo_episodes=DEMOS, demo_pretrain_steps=PRETRAIN_STEPS, buffer_size=80)


def train_with_demos(output_dir: Path, stop_after: int | None = None,
                     robots: int = 1) -> tuple[Runner, StepLog, list[str]]:
    envs, hooks, lines = [DirectEnv() for _ in range(robots)], StepLog(), []
    try:
        runner = Runner(envs if robots > 1 else envs[0], train_run(output_dir), demo_dqn(), hooks=hooks,
                        log=lines.append)
        if stop_after is not None:
            runner.should_stop = lambda: runner.next_episode >= stop_after
        runner.execute()
    finally:
        for env in envs:
            env.close()
    return runner, hooks, lines


@pytest.fixture(scope="module")
def demonstrated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    runner, hooks, lines = train_with_demos(tmp_path_factory.mktemp("demos"))
    return {"runner": runner, "hooks": hooks, "lines": lines}


def baseline_steps(output_dir: Path, episodes: int) -> list[StepRecord]:
    """The training arenas (seed 0, the learner's layout) driven by baseline mode: a fresh controller."""
    env, hooks = DirectEnv(), StepLog()
    try:
        Runner(env, RunConfig(mode="baseline", eval_episodes=episodes, eval_seed=0, max_steps=MAX_STEPS,
                              output_dir=output_dir), tiny_dqn(), hooks=hooks, log=lambda _line: None).execute()
    finally:
        env.close()
    return hooks.steps


def test_the_first_episodes_are_the_controllers_and_stay_in_replay_flagged(demonstrated: dict[str, Any],
                                                                           tmp_path: Path) -> None:
    runner, steps = demonstrated["runner"], demonstrated["hooks"].steps
    records, replay = runner.records, runner.learner.replay
    demo_steps = [step for step in steps if step.episode < DEMOS]
    assert [(s.episode, s.step, s.action, s.reward, s.distance) for s in demo_steps] == [
        (s.episode, s.step, s.action, s.reward, s.distance) for s in baseline_steps(tmp_path, DEMOS)]
    assert all(step.epsilon == 0.0 and step.q_values == [] for step in demo_steps)
    assert [record.epsilon for record in records[:DEMOS]] == [0.0] * DEMOS
    # Replay keeps exactly their transitions in its first slots, flagged, while the ring wraps past them.
    assert replay.demonstrations == len(demo_steps) == sum(record.steps for record in records[:DEMOS])
    assert replay.actions[:replay.demonstrations].tolist() == [step.action for step in demo_steps]
    assert replay.total_added == sum(record.steps for record in records) > replay.capacity
    # Pre-training once, right after them; then epsilon-greedy on the schedule as always.
    assert [line for line in demonstrated["lines"] if line.startswith("[train] pre-trained")] == [
        line for line in demonstrated["lines"] if line.startswith(
            f"[train] pre-trained on {len(demo_steps)} demonstration transitions: {PRETRAIN_STEPS} gradient steps")]
    assert sum(line.startswith("[train] pre-trained") for line in demonstrated["lines"]) == 1
    total = replay.total_added
    assert runner.learner.gradient_steps == PRETRAIN_STEPS + sum(1 for n in range(total) if n >= 20 and n % 4 == 0)
    later = [step for step in steps if step.episode >= DEMOS]
    assert [record.epsilon for record in records[DEMOS:]] == [epsilon_at(e, demo_dqn()) for e in range(DEMOS, EPISODES)]
    assert all(len(step.q_values) == 5 and step.epsilon == records[step.episode].epsilon for step in later)
    assert any(step.action != int(np.argmax(step.q_values)) for step in later)  # it explores


@pytest.mark.parametrize("stop_after", [None, 1, DEMOS], ids=["again", "inside_demos", "after_pretraining"])
def test_a_run_with_demonstrations_is_deterministic_and_resumes_exactly(demonstrated: dict[str, Any], tmp_path: Path,
                                                                        stop_after: int | None) -> None:
    if stop_after is not None:
        stopped, _, _ = train_with_demos(tmp_path, stop_after)
        assert len(stopped.records) == stop_after
    runner, _, lines = train_with_demos(tmp_path)
    reference = demonstrated["runner"]
    assert comparable(runner.records) == comparable(reference.records)
    # Pre-trained once over both starts: a run resumed after it does not do it again.
    assert sum(line.startswith("[train] pre-trained") for line in lines) == int(stop_after != DEMOS)
    assert runner.learner.gradient_steps == reference.learner.gradient_steps
    for network in ("online", "target"):
        expected = getattr(reference.learner, network).state_dict()
        for name, tensor in getattr(runner.learner, network).state_dict().items():
            assert torch.equal(tensor, expected[name]), (network, name)
    replay, expected_replay = runner.learner.replay, reference.learner.replay
    assert replay.demonstrations == expected_replay.demonstrations
    np.testing.assert_array_equal(replay.observations, expected_replay.observations)


def test_demonstrations_with_several_robots_end_their_round_and_stay_deterministic(demonstrated: dict[str, Any],
                                                                                   tmp_path: Path) -> None:
    first, hooks, lines = train_with_demos(tmp_path / "a", robots=2)
    records = first.records
    assert [(r.robot, r.epsilon) for r in records[:DEMOS]] == [(0, 0.0), (1, 0.0)]
    # The controller's episodes depend on their arenas alone: as with one robot (but for what was learned meanwhile).
    driven = ("episode", "steps", "success", "episode_return", "final_distance")
    assert [[getattr(r, name) for name in driven] for r in records[:DEMOS]] == [
        [getattr(r, name) for name in driven] for r in demonstrated["runner"].records[:DEMOS]]
    assert first.learner.replay.demonstrations == sum(r.steps for r in records[:DEMOS])
    assert all(step.q_values == [] for step in hooks.steps if step.episode < DEMOS)
    assert all(len(step.q_values) == 5 for step in hooks.steps if step.episode >= DEMOS)
    assert sum(line.startswith("[train] pre-trained") for line in lines) == 1
    again, _, _ = train_with_demos(tmp_path / "b", robots=2)
    assert comparable(again.records) == comparable(records)
    assert all(torch.equal(a, b) for a, b in zip(again.learner.online.state_dict().values(),
                                                 first.learner.online.state_dict().values()))


# --- the planner teacher: demonstrations, labels on every step, steps it takes (DAgger) ----------------
def planner_dqn(**overrides: Any) -> Any:
    return tiny_dqn("strong", teacher="planner", layout="anywhere", **overrides)


def train_with_planner(output_dir: Path, dqn: Any, robots: int = 1) -> tuple[Runner, StepLog]:
    envs, hooks = [DirectEnv() for _ in range(robots)], StepLog()
    try:
        runner = Runner(envs if robots > 1 else envs[0], RunConfig(episodes=4, episodes_per_part=PER_PART,
                                                                    max_steps=60, output_dir=output_dir),
                        dqn, hooks=hooks, log=lambda _line: None)
        runner.execute()
    finally:
        for env in envs:
            env.close()
    return runner, hooks


def test_the_planners_demonstrations_reach_the_victim(tmp_path: Path) -> None:
    runner, hooks = train_with_planner(tmp_path, planner_dqn(demo_episodes=2))
    assert [record.success for record in runner.records[:2]] == [True, True]
    assert all(step.q_values == [] and step.epsilon == 0.0 for step in hooks.steps if step.episode < 2)
    assert runner.learner.replay.demonstrations == sum(record.steps for record in runner.records[:2])


def test_the_planner_labels_every_training_step_and_takes_its_share(tmp_path: Path) -> None:
    dqn = planner_dqn(teacher_labels=True, teacher_mix=1.0, teacher_mix_episodes=8)
    runner, hooks = train_with_planner(tmp_path / "one", dqn)
    replay = runner.learner.replay
    stored = replay.total_added
    assert stored == sum(record.steps for record in runner.records)
    assert (replay.teacher_actions[:stored] >= 0).all()
    # The planner's steps carry no Q-values; the student's do, and beta = 1 - episode / 8 gives it more later.
    taken = [[not step.q_values for step in hooks.steps if step.episode == e] for e in range(4)]
    assert np.mean(taken[0]) > np.mean(taken[3]) > 0.3
    again, _ = train_with_planner(tmp_path / "two", dqn)
    assert comparable(again.records) == comparable(runner.records)
    np.testing.assert_array_equal(again.learner.replay.teacher_actions, replay.teacher_actions)
    # Two robots: each robot's planner plans in its own arena.
    pair, _ = train_with_planner(tmp_path / "pair", dqn, robots=2)
    assert {record.robot for record in pair.records} == {0, 1}
    assert (pair.learner.replay.teacher_actions[:pair.learner.replay.total_added] >= 0).all()

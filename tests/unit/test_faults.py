"""Faults cost time, never results (no ROS processes): a world lost mid-episode, a full disk under the
checkpoint or the bag, an evaluation restarted by its supervisor."""

from __future__ import annotations

import errno
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from worlds import LosingEnv

import sar_agent.run.files as run_files
import sar_agent.run.outage as outage
from sar_agent.atomic import WriteError, explain
from sar_agent.checkpoint import load_checkpoint
from sar_agent.envs import DirectEnv
from sar_agent.trainer import CHECKPOINT_NAME, EpisodeRecord, RunConfig, RunHooks, Runner

from configs import config_named

PER_PART, MAX_STEPS = 3, 20
COMPARED = ("mode", "part", "episode", "steps", "success", "episode_return", "epsilon", "loss", "arena_seed",
            "arena_index", "final_distance", "shift")


def tiny(preset: str, **overrides: Any):
    settings = dict(learning_starts=15, buffer_size=400, batch_size=8, target_update_interval=30,
                    episodes_per_part=PER_PART, epsilon_decay_episodes=2)
    return config_named(preset, **{**settings, **overrides})


def comparable(records: list[EpisodeRecord]) -> list[tuple]:
    return [tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in
                  (getattr(r, name) for name in COMPARED)) for r in records]


class Broken(RunHooks):
    def __init__(self) -> None:
        self.broken: list[tuple[str, int]] = []
        self.ended: list[int] = []

    def on_episode_broken(self, mode: str, episode: int, robot: int = 0) -> None:
        self.broken.append((mode, episode))

    def on_episode_saved(self, record: EpisodeRecord) -> None:
        self.ended.append(record.episode)


@pytest.fixture(autouse=True)
def no_pauses(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(outage, "RECONNECT_FIRST_PAUSE_SEC", 0.0)


def train(out: Path, preset: str, env: DirectEnv, episodes: int = 5, hooks: RunHooks | None = None,
          **run: Any) -> Runner:
    runner = Runner(env, RunConfig(episodes=episodes, episodes_per_part=PER_PART, max_steps=MAX_STEPS,
                                   output_dir=out, **run), tiny(preset), hooks=hooks or RunHooks(),
                    log=lambda _line: None)
    try:
        runner.execute()
    finally:
        env.close()
    return runner


def learner_state(runner: Runner) -> tuple[dict[str, torch.Tensor], np.ndarray]:
    replay = runner.learner.replay
    return runner.learner.online.state_dict(), replay.observations[:len(replay)].copy()


@pytest.mark.parametrize("preset", ["paper", "strong"])
def test_a_world_lost_mid_episode_changes_nothing_in_the_run(preset: str, tmp_path: Path) -> None:
    clean = train(tmp_path / "clean", preset, LosingEnv())
    # Lost in the first episode, in the reset of the third, mid-episode twice in the fourth.
    env, hooks = LosingEnv([(0, 7), (2, 0), (3, 5), (3, 12)]), Broken()
    faulty = train(tmp_path / "faulty", preset, env, hooks=hooks)
    assert comparable(faulty.records) == comparable(clean.records)
    clean_weights, clean_replay = learner_state(clean)
    faulty_weights, faulty_replay = learner_state(faulty)
    assert all(torch.equal(clean_weights[k], faulty_weights[k]) for k in clean_weights)
    assert np.array_equal(clean_replay, faulty_replay)  # no transition of a broken episode stayed
    assert hooks.broken == [("train", 0), ("train", 2), ("train", 3), ("train", 3)]
    assert hooks.ended == [0, 1, 2, 3, 4]  # a broken episode never ends: it runs again
    assert env.reconnects == 4
    interruptions = faulty.faults["interruptions"]
    assert [(i["mode"], i["episode"]) for i in interruptions] == [("train", 0), ("train", 2), ("train", 3)]
    assert interruptions[0]["reason"] == "lost at episode 0 step 7"
    summary = json.loads((tmp_path / "faulty" / "episodes_summary.json").read_text())
    assert summary["faults"]["interruptions"] == interruptions
    assert summary["table1"] == json.loads((tmp_path / "clean" / "episodes_summary.json").read_text())["table1"]


def test_a_world_lost_during_evaluation_changes_nothing_either(tmp_path: Path) -> None:
    trained = train(tmp_path / "run", "paper", LosingEnv(), episodes=2)
    checkpoint = trained.run.output_dir / CHECKPOINT_NAME

    def evaluate(env: LosingEnv, out: Path) -> list[EpisodeRecord]:
        run = RunConfig(mode="eval", eval_episodes=3, max_steps=MAX_STEPS, eval_epsilon=0.3, output_dir=out,
                        checkpoint=checkpoint)
        try:
            return Runner(env, run, tiny("paper"), log=lambda _line: None).execute()
        finally:
            env.close()

    # eval_epsilon draws from the learner's generator: a rerun must draw the same again.
    assert comparable(evaluate(LosingEnv([(1, 9)]), tmp_path / "faulty")) == \
        comparable(evaluate(LosingEnv(), tmp_path / "clean"))


def test_a_world_that_never_comes_back_fails_after_reconnect_timeout(tmp_path: Path) -> None:
    env = LosingEnv([(0, 0)] * 1000)
    with pytest.raises(TimeoutError, match=r"did not come back within 0 s \(lost at episode 0 step 0\).*resumes"):
        train(tmp_path, "paper", env, reconnect_timeout=0.0)
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["next_episode"] == 0  # written before the first episode


def test_a_stop_asked_while_waiting_for_the_world_ends_the_run_incomplete(tmp_path: Path) -> None:
    env, asked = LosingEnv([(1, 3)] * 1000), []
    runner = Runner(env, RunConfig(episodes=3, episodes_per_part=PER_PART, max_steps=MAX_STEPS, output_dir=tmp_path),
                    tiny("paper"), log=asked.append, should_stop=lambda: any("broken off" in line for line in asked))
    records = runner.execute()
    env.close()
    assert [r.episode for r in records] == [0] and not runner.complete
    assert "episode 2 broken off: lost at episode 1 step 3. Waiting up to 600 s" in asked[-1]


def test_a_full_disk_stops_the_run_with_the_last_checkpoint_standing_and_it_resumes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clean = train(tmp_path / "clean", "strong", LosingEnv())
    out, saves = tmp_path / "faulty", []
    real_save = run_files.save_checkpoint

    def save_until_the_disk_is_full(path: Path, payload: dict[str, Any]) -> None:
        saves.append(payload["next_episode"])
        if payload["next_episode"] == 3:  # the checkpoint after the third episode
            raise explain(OSError(errno.ENOSPC, "No space left on device"), path)
        real_save(path, payload)

    monkeypatch.setattr(run_files, "save_checkpoint", save_until_the_disk_is_full)
    with pytest.raises(WriteError, match=r"cannot write .*checkpoint.pt: no space left on the device of .* "
                                         r"\(.* MiB free\): free some space .* a training run resumes"):
        train(out, "strong", LosingEnv())
    assert load_checkpoint(out / CHECKPOINT_NAME)["next_episode"] == 2  # the previous checkpoint, intact
    monkeypatch.setattr(run_files, "save_checkpoint", real_save)  # space is back
    resumed = train(out, "strong", LosingEnv())
    assert comparable(resumed.records) == comparable(clean.records)
    clean_weights, _ = learner_state(clean)
    assert all(torch.equal(clean_weights[k], v) for k, v in resumed.learner.online.state_dict().items())


def test_an_evaluation_started_again_by_its_launch_resumes_where_it_stopped(tmp_path: Path) -> None:
    trained = train(tmp_path / "run", "paper", LosingEnv(), episodes=2)

    def evaluate(out: Path, launch_id: str, stop_after: int | None = None) -> Runner:
        run = RunConfig(mode="eval", eval_episodes=4, max_steps=MAX_STEPS, eval_epsilon=0.3, output_dir=out,
                        checkpoint=trained.run.output_dir / CHECKPOINT_NAME, launch_id=launch_id)
        env = LosingEnv()
        runner = Runner(env, run, tiny("paper"), log=lambda _line: None,
                        should_stop=lambda: stop_after is not None and len(runner.records) >= stop_after)
        try:
            runner.execute()
        finally:
            env.close()
        return runner

    clean = evaluate(tmp_path / "clean", "")
    assert evaluate(tmp_path / "faulty", "launch-a", stop_after=2).next_episode == 2  # the agent dies here
    resumed = evaluate(tmp_path / "faulty", "launch-a")  # its supervisor starts it again
    assert comparable(resumed.records) == comparable(clean.records)
    assert evaluate(tmp_path / "faulty", "launch-b", stop_after=1).next_episode == 1  # a new launch starts over


def test_checkpoints_from_before_an_episode_could_be_cut_short_still_load(tmp_path: Path) -> None:
    row = {name: 0 for name in COMPARED} | {"mode": "train", "shift": "", "steps_per_second": 1.0, "wall_time": 1.0,
                                            "timed_out": False}
    assert EpisodeRecord.from_dict(row).mode == "train"

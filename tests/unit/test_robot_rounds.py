"""Several robots, one learner (no ROS): DirectEnvs stepping together behind the same Runner.

A run with N robots is deterministic, resumes exactly, hands a lost robot's round to the others,
and a greedy evaluation gives the same episodes whichever robot runs them.
"""

from __future__ import annotations

import json
import math
import os
import signal
from pathlib import Path
from typing import Any

import pytest
import torch
from worlds import LosingEnv

import sar_agent.run.outage as outage
from sar_agent.checkpoint import load_checkpoint
from sar_agent.dqn import DQNLearner
from sar_agent.envs import DirectEnv
from sar_agent.process_env import ProcessEnv
from sar_agent.trainer import CHECKPOINT_NAME, EpisodeRecord, RunConfig, RunHooks, Runner, StepRecord

from configs import config_named

PER_PART, MAX_STEPS, EPISODES = 3, 20, 6
COMPARED = ("mode", "part", "episode", "steps", "success", "episode_return", "epsilon", "loss", "arena_seed",
            "arena_index", "final_distance")


def tiny() -> Any:
    return config_named("strong", learning_starts=15, buffer_size=400, batch_size=8, target_update_interval=30,
                        episodes_per_part=PER_PART, epsilon_decay_episodes=2)


def comparable(records: list[EpisodeRecord], with_robot: bool = True) -> list[tuple]:
    names = COMPARED + (("robot",) if with_robot else ())
    return [tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in
                  (getattr(r, name) for name in names)) for r in records]


class Steps(RunHooks):
    def __init__(self) -> None:
        self.steps: list[StepRecord] = []
        self.broken: list[tuple[str, int, int]] = []

    def on_step(self, record: StepRecord) -> None:
        self.steps.append(record)

    def on_episode_broken(self, mode: str, episode: int, robot: int) -> None:
        self.broken.append((mode, episode, robot))


@pytest.fixture(autouse=True)
def no_pauses(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(outage, "RECONNECT_FIRST_PAUSE_SEC", 0.0)


def train(out: Path, envs: list[DirectEnv], episodes: int = EPISODES, hooks: RunHooks | None = None,
          should_stop: Any = lambda: False) -> Runner:
    runner = Runner(envs, RunConfig(episodes=episodes, episodes_per_part=PER_PART, max_steps=MAX_STEPS,
                                    output_dir=out, round_episodes=len(envs)), tiny(), hooks=hooks or RunHooks(),
                    log=lambda _line: None,
                    should_stop=should_stop)
    try:
        runner.execute()
    finally:
        for env in envs:
            env.close()
    return runner


def weights(runner: Runner) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in runner.learner.online.state_dict().items()}


def same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_two_robots_run_the_same_episodes_twice_and_learn_from_every_step(tmp_path: Path) -> None:
    hooks = Steps()
    first = train(tmp_path / "a", [DirectEnv(), DirectEnv()], hooks=hooks)
    second = train(tmp_path / "b", [DirectEnv(), DirectEnv()])
    assert comparable(first.records) == comparable(second.records)
    assert same_weights(weights(first), weights(second))
    assert [r.episode for r in first.records] == list(range(EPISODES))
    # Rounds of two, cut at the end of each part of three: episodes 0,1 | 2 | 3,4 | 5.
    assert [r.robot for r in first.records] == [0, 1, 0, 0, 1, 0]
    assert {s.robot for s in hooks.steps} == {0, 1}
    # One replay, one learner: every env step of both robots went in, the preset's ratio per step.
    assert first.learner.env_steps == sum(r.steps for r in first.records) == len(hooks.steps)
    assert (tmp_path / "a" / "episodes.csv").read_text().splitlines()[0].endswith(",robot,layout")
    # The run's wall time is the rounds', less than its episodes' (two ran at once) added up.
    summary = json.loads((tmp_path / "a" / "episodes_summary.json").read_text())
    assert summary["robots"] == 2 and 0 < summary["wall_time_s"] < sum(r.wall_time for r in first.records)


def test_robots_stepping_together_choose_their_actions_in_one_forward_pass(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    batch_sizes: list[int] = []
    act_batch = DQNLearner.act_batch

    def counting(self: Any, observations: Any, *args: Any) -> Any:
        batch_sizes.append(len(observations))
        return act_batch(self, observations, *args)

    monkeypatch.setattr(DQNLearner, "act_batch", counting)
    runner = train(tmp_path, [DirectEnv(), DirectEnv()])
    # Every step's action came from a batch (an episode's first action and one after each step but
    # its last), and both robots shared one while both ran: only a round's tail acts alone.
    actions = sum(record.steps for record in runner.records)
    assert sum(batch_sizes) == actions
    assert set(batch_sizes) == {1, 2} and len(batch_sizes) < 0.75 * actions


def test_a_greedy_evaluation_is_the_same_with_one_robot_or_three(tmp_path: Path) -> None:
    trained = train(tmp_path / "run", [DirectEnv()], episodes=2)

    def evaluate(robots: int, out: Path) -> list[EpisodeRecord]:
        envs = [DirectEnv() for _ in range(robots)]
        run = RunConfig(mode="eval", eval_episodes=5, max_steps=MAX_STEPS, output_dir=out,
                        checkpoint=trained.run.output_dir / CHECKPOINT_NAME)
        try:
            return Runner(envs, run, tiny(), log=lambda _line: None).execute()
        finally:
            for env in envs:
                env.close()

    three = evaluate(3, tmp_path / "three")
    assert comparable(three, with_robot=False) == comparable(evaluate(1, tmp_path / "one"), with_robot=False)
    assert {r.robot for r in three} == {0, 1, 2}


def test_two_robots_resume_exactly_after_a_stop(tmp_path: Path) -> None:
    clean = train(tmp_path / "clean", [DirectEnv(), DirectEnv()])
    done: list[int] = []

    class Count(RunHooks):
        def on_episode_saved(self, record: EpisodeRecord) -> None:
            done.append(record.episode)

    first = train(tmp_path / "run", [DirectEnv(), DirectEnv()], hooks=Count(), should_stop=lambda: len(done) >= 3)
    assert not first.complete and load_checkpoint(tmp_path / "run" / CHECKPOINT_NAME)["next_episode"] == 3
    resumed = train(tmp_path / "run", [DirectEnv(), DirectEnv()])
    assert comparable(resumed.records) == comparable(clean.records)
    assert same_weights(weights(resumed), weights(clean))


def test_a_lost_robot_s_round_runs_again_on_the_other_and_the_robot_is_used_again(tmp_path: Path) -> None:
    hooks, lines = Steps(), []
    lossy = LosingEnv([(4, 5)], unavailable_for=2)  # robot 1 is lost 5 steps into episode 5 (round 4-5)
    envs = [DirectEnv(), lossy]
    runner = Runner(envs, RunConfig(episodes=9, episodes_per_part=PER_PART, max_steps=MAX_STEPS, output_dir=tmp_path,
                                    round_episodes=2), tiny(), hooks=hooks, log=lines.append)
    runner.execute()
    for env in envs:
        env.close()
    assert [r.episode for r in runner.records] == list(range(9)) and runner.complete
    # Rounds 0-1 | 2 | 3-4 | 5 | 6-7 | 8: both episodes of the broken round ran again, on robot 0
    # alone while robot 1 did not answer; robot 1 was used again once it did.
    assert hooks.broken == [("train", 3, 0), ("train", 4, 1)]
    assert [r.robot for r in runner.records] == [0, 1, 0, 0, 0, 0, 0, 1, 0]
    assert lossy.reconnects == 1 and lossy.episodes_run == [1, 4, 7]
    assert runner.faults["interruptions"] == [{"mode": "train", "episode": 3, "reason": "lost at episode 4 step 5",
                                               "lost_s": runner.faults["interruptions"][0]["lost_s"],
                                               "robots_lost": [1]}]
    assert any("robot 1 (1) lost: lost at episode 4 step 5" in line and "1 other robot(s)" in line for line in lines)
    assert any("robot 1 (1) back after" in line for line in lines)
    assert runner.learner.env_steps == sum(r.steps for r in runner.records)


def test_worlds_in_processes_of_their_own_give_the_same_run_as_in_process(tmp_path: Path) -> None:
    in_process = train(tmp_path / "direct", [DirectEnv(), DirectEnv()], episodes=3)
    in_processes = train(tmp_path / "processes", [ProcessEnv(), ProcessEnv()], episodes=3)
    assert comparable(in_processes.records) == comparable(in_process.records)
    assert same_weights(weights(in_processes), weights(in_process))


def test_a_killed_world_process_is_a_lost_robot_and_a_new_one_takes_its_place(tmp_path: Path) -> None:
    envs, lines = [ProcessEnv(), ProcessEnv()], []
    killed: list[int] = []

    class KillOnce(RunHooks):
        def on_step(self, record: StepRecord) -> None:
            if record.episode == 2 and record.step == 3 and not killed:
                killed.append(envs[1].pid)
                os.kill(envs[1].pid, signal.SIGKILL)

    runner = Runner(envs, RunConfig(episodes=EPISODES, episodes_per_part=PER_PART, max_steps=MAX_STEPS,
                                    output_dir=tmp_path, round_episodes=2), tiny(), hooks=KillOnce(), log=lines.append)
    try:
        runner.execute()
    finally:
        for env in envs:
            env.close()
    assert runner.complete and [r.episode for r in runner.records] == list(range(EPISODES))
    assert killed and envs[1].pid != killed[0]
    assert any("robot 1 (1) lost: the world's process" in line for line in lines), lines
    assert runner.faults["interruptions"][0]["robots_lost"] == [1]


def test_rounds_default_to_one_episode_for_one_robot_and_25_for_several(tmp_path: Path) -> None:
    envs = [DirectEnv(), DirectEnv()]
    try:
        def first_rounds(robots: int, **run: Any) -> list[range]:
            runner = Runner(envs[:robots], RunConfig(episodes=400, output_dir=tmp_path, **run), tiny(),
                            log=lambda _line: None)
            rounds = []
            for start in (0, 30, 75):
                runner.next_episode = start
                rounds.append(runner._next_round())
            return rounds

        assert first_rounds(1) == [range(0, 1), range(30, 31), range(75, 76)]
        # Never across a part's end (episodes 49 | 50).
        assert first_rounds(2) == [range(0, 25), range(30, 50), range(75, 100)]
        assert first_rounds(2, round_episodes=2) == [range(0, 2), range(30, 32), range(75, 77)]
    finally:
        for env in envs:
            env.close()

"""TensorBoard event files of short in-process runs (DirectEnv), read back with TensorBoard's own reader."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from test_behaviour_pin import assert_matches_pin, fingerprint
from test_behaviour_pin import dqn as pinned_dqn

from sar_agent.dqn import UpdateMeter
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.tensorboard_log import TensorBoardConfig, TensorBoardLog
from sar_agent.trainer import EVAL, TRAIN, EpisodeRecord, HookChain, RunConfig, RunHooks, Runner

EPISODES, PER_PART, MAX_STEPS, EVAL_EPISODES = 6, 3, 25, 2
EPISODE_TAGS = {"return", "steps", "success", "epsilon", "loss", "success_rate_50", "steps_per_second"}
LEARNER_TAGS = {"loss", "td_loss", "max_q", "grad_norm", "replay_size"}
CONFIG = TensorBoardConfig(updates_per_point=5)


def tiny_dqn() -> Any:
    return make_config("strong", learning_starts=20, buffer_size=300, batch_size=8, target_update_interval=40,
                       episodes_per_part=PER_PART, epsilon_decay_episodes=1, validation_episodes=1, torch_threads=1)


def run(out: Path, mode: str = TRAIN, robots: int = 1, stop_after: int | None = None, hooks: RunHooks | None = None,
        **run_fields: Any) -> Runner:
    envs = [DirectEnv() for _ in range(robots)]
    try:
        with TensorBoardLog(CONFIG, log=lambda _line: None) as board:
            runner = Runner(envs if robots > 1 else envs[0],
                            RunConfig(mode=mode, episodes=EPISODES, episodes_per_part=PER_PART, max_steps=MAX_STEPS,
                                      eval_episodes=EVAL_EPISODES, output_dir=out, **run_fields),
                            tiny_dqn(), hooks=HookChain(board, hooks) if hooks else board, log=lambda _line: None)
            if stop_after is not None:
                runner.should_stop = lambda: runner.next_episode >= stop_after
            runner.execute()
        return runner
    finally:
        for env in envs:
            env.close()


def scalars(out: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar tag of the run folder's event files (all of them, in the order written): (step, value)."""
    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def steps(points: list[tuple[int, float]]) -> list[int]:
    return [step for step, _value in points]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("board")
    runner = run(out)
    run(out, mode=EVAL)
    return {"out": out, "records": runner.records, "tags": scalars(out)}


def test_a_run_writes_its_episodes_learner_validation_and_evaluation(trained: dict[str, Any]) -> None:
    tags, records = trained["tags"], trained["records"]
    assert set(tags) == ({f"train/{name}" for name in EPISODE_TAGS} | {f"learner/{name}" for name in LEARNER_TAGS}
                         | {f"validate/{name}" for name in ("success_rate", "average_steps", "average_return")}
                         | {f"eval_{EVAL_EPISODES}/{name}" for name in EPISODE_TAGS - {"loss"}})
    assert steps(tags["train/return"]) == list(range(EPISODES))
    assert [value for _step, value in tags["train/return"]] == pytest.approx([r.episode_return for r in records])
    assert [value for _step, value in tags["train/steps"]] == [r.steps for r in records]
    wins = [float(r.success) for r in records]
    assert [value for _step, value in tags["train/success_rate_50"]] == pytest.approx(
        [sum(wins[:k + 1]) / (k + 1) for k in range(EPISODES)])
    # An episode before the first update has no loss: no point rather than nan.
    assert steps(tags["train/loss"]) == [r.episode for r in records if r.loss == r.loss]
    assert steps(tags[f"eval_{EVAL_EPISODES}/return"]) == list(range(EVAL_EPISODES))
    assert steps(tags["validate/success_rate"]) == [PER_PART, 2 * PER_PART]  # after each part


def test_learner_points_come_every_n_updates_at_rising_env_steps(trained: dict[str, Any]) -> None:
    tags = trained["tags"]
    points = steps(tags["learner/td_loss"])
    assert len(points) >= 3 and points == sorted(set(points))
    assert points[-1] <= sum(r.steps for r in trained["records"])
    assert all(value > 0 for _step, value in tags["learner/grad_norm"])
    sizes = [value for _step, value in tags["learner/replay_size"]]
    assert sizes == sorted(sizes) and sizes[-1] <= 300


def test_a_resumed_run_appends_each_step_once(tmp_path: Path) -> None:
    run(tmp_path, stop_after=3)
    first = scalars(tmp_path)
    assert steps(first["train/return"]) == [0, 1, 2]
    run(tmp_path)
    tags = scalars(tmp_path)
    assert len(list((tmp_path / "tensorboard").iterdir())) == 2  # one file per process, the first left as it was
    assert steps(tags["train/return"]) == list(range(EPISODES))
    learner, before = steps(tags["learner/td_loss"]), steps(first["learner/td_loss"])
    assert learner == sorted(set(learner)) and learner[:len(before)] == before
    expected = json.loads((tmp_path / "episodes_summary.json").read_text())["table2"]["episodes"]
    assert len(tags["train/success"]) == expected


def test_several_robots_have_a_set_each(tmp_path: Path) -> None:
    runner = run(tmp_path, robots=2, round_episodes=2)
    tags = scalars(tmp_path)
    for robot in (0, 1):
        assert {f"robot_{robot}/train/{name}" for name in EPISODE_TAGS - {"loss"}} <= set(tags)
        assert steps(tags[f"robot_{robot}/train/return"]) == [r.episode for r in runner.records if r.robot == robot]
    assert "learner/td_loss" in tags and not any(tag.startswith("train/") for tag in tags)


def test_the_board_leaves_the_run_as_it_was(tmp_path: Path) -> None:
    """The behaviour pin's one-robot run, with event files written: the same episodes and weights."""
    envs = DirectEnv()
    try:
        with TensorBoardLog(TensorBoardConfig(updates_per_point=1)) as board:
            runner = Runner(envs, RunConfig(episodes=6, episodes_per_part=4, max_steps=40, output_dir=tmp_path),
                            pinned_dqn(), hooks=board, log=lambda _line: None)
            runner.execute()
    finally:
        envs.close()
    assert_matches_pin(fingerprint(tmp_path, runner), "one_robot")
    assert len(scalars(tmp_path)["learner/grad_norm"]) > 10


# --- the hook alone ------------------------------------------------------------------------
def fake_learner(env_steps: int, meter: UpdateMeter) -> Any:
    return SimpleNamespace(updates=meter, env_steps=env_steps, replay=[0] * env_steps)


def record(episode: int, mode: str = TRAIN) -> EpisodeRecord:
    return EpisodeRecord(mode, 0, episode, 10, episode % 2 == 0, 1.0, 0.5, 0.1, 0, episode, 20.0, 0.5, 0.3)


def test_a_broken_round_drops_its_learner_points_and_a_late_one_waits(tmp_path: Path) -> None:
    meter = UpdateMeter()
    with TensorBoardLog(TensorBoardConfig(updates_per_point=2)) as board:
        board.on_run_prepared(RunConfig(output_dir=tmp_path), 1, [record(0), record(1)])
        for env_step in (10, 11, 12):
            meter.add(1.0, 0.5, 2.0, 3.0)
            board.on_updates(fake_learner(env_step, meter))  # 2 updates at 11; the third waits for a second
        board.on_episode_saved(record(2))
        meter.add(9.0, 9.0, 9.0, 9.0)
        meter.add(9.0, 9.0, 9.0, 9.0)
        board.on_updates(fake_learner(20, meter))
        board.on_episode_broken(TRAIN, 3, 0)  # the learner is rewound (its meter cleared): 20 runs again
        meter.clear()
        for env_step in (20, 21):
            meter.add(4.0, 4.0, 4.0, 4.0)
            board.on_updates(fake_learner(env_step, meter))
        board.on_episode_saved(record(3))
    tags = scalars(tmp_path)
    assert tags["learner/td_loss"] == [(11, 0.5), (21, 4.0)]
    assert tags["learner/replay_size"] == [(11, 11.0), (21, 21.0)]
    # The window starts with the stored episodes: 0 won, 1 lost, 2 won, 3 lost.
    assert [value for _step, value in tags["train/success_rate_50"]] == pytest.approx([2 / 3, 2 / 4])


def test_a_folder_it_cannot_write_stops_the_curves_not_the_run(tmp_path: Path) -> None:
    (tmp_path / "tensorboard").write_text("a file where the folder goes")
    lines: list[str] = []
    with TensorBoardLog(log=lines.append) as board:
        board.on_run_prepared(RunConfig(output_dir=tmp_path), 1, [])
        board.on_episode_saved(record(0))
    assert len(lines) == 1 and "TensorBoard event files stopped" in lines[0]


def test_config_is_checked() -> None:
    with pytest.raises(ValueError, match="updates_per_point"):
        TensorBoardConfig(updates_per_point=0)
    with pytest.raises(ValueError, match="folder"):
        TensorBoardConfig(folder="/tmp/elsewhere")

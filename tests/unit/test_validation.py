"""Model selection on validation arenas inside a training run (DQNConfig.validation_episodes), on DirectEnv."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
import torch

from sar_agent.checkpoint import load_checkpoint
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.trainer import (
    BEST_NAME,
    CHECKPOINT_NAME,
    EVAL,
    VALIDATE,
    VALIDATION_SEED_OFFSET,
    ModelSelection,
    RunConfig,
    RunHooks,
    Runner,
)

from configs import config_named

EPISODES, PER_PART, MAX_STEPS, VALIDATION_EPISODES = 6, 2, 20, 2


def tiny_dqn(validation_episodes: int, validation_from_part: int = 2, **overrides: Any):
    return make_config("strong", learning_starts=20, buffer_size=300, batch_size=8, target_update_interval=40,
                       episodes_per_part=PER_PART, epsilon_decay_episodes=1, validation_episodes=validation_episodes,
                       validation_from_part=validation_from_part, **overrides)


def train_run(output_dir: Path) -> RunConfig:
    return RunConfig(episodes=EPISODES, episodes_per_part=PER_PART, max_steps=MAX_STEPS, output_dir=output_dir)


class Starts(RunHooks):
    def __init__(self) -> None:
        self.starts: list[tuple[str, int]] = []

    def on_episode_start(self, mode: str, episode: int, robot: int = 0) -> None:
        self.starts.append((mode, episode))


def train(output_dir: Path, validation_episodes: int, hooks: RunHooks | None = None,
          should_stop: Any = lambda: False) -> Runner:
    env = DirectEnv()
    try:
        runner = Runner(env, train_run(output_dir), tiny_dqn(validation_episodes), hooks=hooks or RunHooks(),
                        log=lambda _line: None, should_stop=should_stop)
        runner.execute()
        return runner
    finally:
        env.close()


def weights(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path)["learner"]["online"]


def csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The same tiny training run without and with validation (after parts 2 and 3)."""
    plain_dir, validated_dir = tmp_path_factory.mktemp("plain"), tmp_path_factory.mktemp("validated")
    hooks = Starts()
    return {"plain": train(plain_dir, 0), "validated": train(validated_dir, VALIDATION_EPISODES, hooks),
            "plain_dir": plain_dir, "validated_dir": validated_dir, "starts": hooks.starts}


def test_validation_leaves_the_training_trajectory_unchanged(runs: dict[str, Any]) -> None:
    plain, validated = runs["plain"], runs["validated"]
    assert [r.episode_return for r in validated.records] == [r.episode_return for r in plain.records]
    final_plain, final_validated = weights(runs["plain_dir"] / CHECKPOINT_NAME), \
        weights(runs["validated_dir"] / CHECKPOINT_NAME)
    assert all(torch.equal(final_plain[k], final_validated[k]) for k in final_plain)
    assert not (runs["plain_dir"] / BEST_NAME).exists() and not (runs["plain_dir"] / "validation.csv").exists()


def test_validation_runs_greedy_on_its_own_arenas_after_each_due_part(runs: dict[str, Any]) -> None:
    validated = runs["validated"]
    assert [v["part"] for v in validated.validations] == [2, 3]  # from part 2 on; parts end at episodes 4, 6
    # Each validation runs right after its part's last episode, before the next part's first.
    starts = runs["starts"]
    assert starts[4:6] == [(VALIDATE, 0), (VALIDATE, 1)] and starts[6] == ("train", 4)
    assert starts[-2:] == [(VALIDATE, 0), (VALIDATE, 1)]
    rows = csv_rows(runs["validated_dir"] / "validation.csv")
    assert len(rows) == 2 * VALIDATION_EPISODES
    assert {r["mode"] for r in rows} == {VALIDATE} and {r["epsilon"] for r in rows} == {"0.0"}
    assert {int(r["arena_seed"]) for r in rows} == {VALIDATION_SEED_OFFSET}  # disjoint from training and eval
    assert [int(r["arena_index"]) for r in rows] == [0, 1, 0, 1]  # the same arenas for every candidate
    assert [int(r["part"]) for r in rows] == [1, 1, 2, 2]  # 0-based like training records
    summary = json.loads((runs["validated_dir"] / "episodes_summary.json").read_text())
    assert [v["part"] for v in summary["validation"]] == [2, 3]
    assert summary["best_validation_part"] == validated.best_validation["part"]


def test_best_pt_holds_the_best_validated_weights_and_evaluates(runs: dict[str, Any], tmp_path: Path) -> None:
    validated = runs["validated"]
    best = load_checkpoint(runs["validated_dir"] / BEST_NAME)
    same = ("part", "episodes", "success_rate", "average_steps")  # minimum_steps may be nan (no success)
    assert {k: best["validation"][k] for k in same} == {k: validated.best_validation[k] for k in same}
    if validated.best_validation["part"] == 3:  # the last part: best.pt holds the final weights
        final = weights(runs["validated_dir"] / CHECKPOINT_NAME)
        assert all(torch.equal(final[k], best["learner"]["online"][k]) for k in final)
    env = DirectEnv()
    try:
        run = RunConfig(mode=EVAL, eval_episodes=1, max_steps=MAX_STEPS, output_dir=tmp_path,
                        checkpoint=runs["validated_dir"] / BEST_NAME)
        Runner(env, run, tiny_dqn(0), log=lambda _line: None).execute()
    finally:
        env.close()
    assert run.run_stem == "eval_1_best"  # not mistaken for the last weights' evaluation
    summary = json.loads((tmp_path / "eval_1_best_summary.json").read_text())
    assert summary["checkpoint"].endswith(BEST_NAME) and summary["table2"]["episodes"] == 1


def test_a_tie_goes_to_the_later_weights() -> None:
    selection = ModelSelection(tiny_dqn(2), RunConfig(),
                               validations=[{"part": 4, "success_rate": 0.5, "average_steps": 200.0},
                                            {"part": 5, "success_rate": 0.75, "average_steps": 150.0},
                                            {"part": 6, "success_rate": 0.75, "average_steps": 150.0},
                                            {"part": 7, "success_rate": 0.75, "average_steps": 180.0}])
    assert selection.best["part"] == 6  # success first, then fewer steps, then later


def test_a_run_stopped_during_validation_redoes_it_on_resume(runs: dict[str, Any], tmp_path: Path) -> None:
    """Stopped after the first validation episode of part 2: not complete, and nothing of it kept."""
    calls = {"n": 0}

    def stop_in_validation() -> bool:
        calls["n"] += 1  # polled once per training episode and once per validation episode
        return calls["n"] > 4 + 2  # 4 training episodes, the loop check, validation episode 0

    stopped = train(tmp_path, VALIDATION_EPISODES, should_stop=stop_in_validation)
    assert not stopped.complete and stopped.next_episode == 4 and stopped.validations == []
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["validations"] == []
    resumed = train(tmp_path, VALIDATION_EPISODES)
    assert resumed.complete
    same = ("part", "episodes", "success_rate", "average_steps")
    assert [{k: v[k] for k in same} for v in resumed.validations] == \
        [{k: v[k] for k in same} for v in runs["validated"].validations]
    assert [r.episode_return for r in resumed.selection.records] == \
        [r.episode_return for r in runs["validated"].selection.records]
    final, reference = weights(tmp_path / CHECKPOINT_NAME), weights(runs["validated_dir"] / CHECKPOINT_NAME)
    assert all(torch.equal(final[k], reference[k]) for k in final)


def test_validation_settings_are_checked_and_the_paper_does_not_validate() -> None:
    with pytest.raises(ValueError, match="validation_episodes"):
        make_config("paper", validation_episodes=-1)
    with pytest.raises(ValueError, match="validation_from_part"):
        make_config("paper", validation_from_part=0)
    assert make_config("paper").validation_episodes == 0 and make_config("strong").validation_episodes == 0
    validated = config_named("strong_validated")
    assert (validated.validation_episodes, validated.validation_from_part) == (20, 4)
    # Apart from validation, strong_validated is strong_nostall: the same training run.
    assert dataclasses.replace(validated, preset="strong_nostall", validation_episodes=0, validation_from_part=1) \
        == config_named("strong_nostall")

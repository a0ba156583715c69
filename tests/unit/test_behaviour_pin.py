"""What a training run does, pinned: a change of structure must not change a single episode or weight.

Three 6-episode `strong` runs on DirectEnv (short episodes, learning from the 20th step): one robot,
two robots stepping together, and one robot stopped after 3 episodes and resumed from its files.
Each one's episodes.csv (but for the wall-clock columns) and a hash of its final online weights
must equal the committed snapshot, with the learner's updates in the agent's thread and in a
process of their own (``learner_process``: the same schedule, so the same runs). On one machine the
runs are the same bit for bit, and the tests say so: the learner process, a second robot's run and
a resumed run are compared exactly with the thread's run made in the same session. Against the
snapshot, made on another machine perhaps, the float columns and the weights' sums are compared to
a relative 1e-5: another CPU's torch kernels change a loss in its eighth digit, not an episode.
A deliberate change of behaviour rewrites it:
``PYTHONPATH=tests:sar_msgs_py:sar_sim:sar_agent .venv/bin/python tests/unit/test_behaviour_pin.py``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import pytest

from sar_agent.envs import DirectEnv
from sar_agent.trainer import RunConfig, Runner

from configs import config_named

SNAPSHOT = Path(__file__).resolve().parent / "snapshots" / "behaviour.json"
CLOCK_COLUMNS = {"steps_per_second", "wall_time"}
FLOAT_COLUMNS = {"episode_return", "epsilon", "loss", "final_distance"}
PIN_TOLERANCE = 1e-5  # relative: a few float32 ulps of another CPU, far below any change of an episode
EPISODES, STOP_AFTER = 6, 3


def dqn() -> Any:
    return config_named("strong", learning_starts=20, buffer_size=300, batch_size=8, target_update_interval=50,
                        episodes_per_part=4, epsilon_decay_episodes=2)


def train(output_dir: Path, robots: int, stop_after: int | None = None, learner_process: bool = False) -> Runner:
    envs = [DirectEnv() for _ in range(robots)]
    try:
        runner = Runner(envs if robots > 1 else envs[0],
                        RunConfig(episodes=EPISODES, episodes_per_part=4, max_steps=40, output_dir=output_dir,
                                  learner_process=learner_process),
                        dqn(), log=lambda _line: None)
        if stop_after is not None:
            runner.should_stop = lambda: runner.next_episode >= stop_after
        runner.execute()
        return runner
    finally:
        for env in envs:
            env.close()


def fingerprint(output_dir: Path, runner: Runner) -> dict[str, Any]:
    with (output_dir / "episodes.csv").open() as handle:
        rows = [{k: v for k, v in row.items() if k not in CLOCK_COLUMNS} for row in csv.DictReader(handle)]
    weights = hashlib.sha256()
    sums = {}
    for name, tensor in sorted(runner.learner.online.state_dict().items()):
        weights.update(name.encode())
        weights.update(tensor.detach().contiguous().numpy().tobytes())
        sums[name] = float(tensor.detach().double().abs().sum())
    return {"episodes": rows, "online_sha256": weights.hexdigest(), "online_abs_sums": sums}


def _close(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        return math.isclose(float(a), float(b), rel_tol=PIN_TOLERANCE, abs_tol=1e-9)
    except ValueError:
        return False


def assert_matches_pin(got: dict[str, Any], name: str) -> None:
    """The snapshot's run ``name``: the same episodes (every column but the floats exactly, those to
    PIN_TOLERANCE) and weights whose per-tensor sums agree to PIN_TOLERANCE."""
    pinned = json.loads(SNAPSHOT.read_text())[name]
    assert len(got["episodes"]) == len(pinned["episodes"])
    for row, pinned_row in zip(got["episodes"], pinned["episodes"]):
        assert row.keys() == pinned_row.keys()
        for column, value in row.items():
            close = _close(value, pinned_row[column]) if column in FLOAT_COLUMNS else value == pinned_row[column]
            assert close, f"episode {row['episode']}, {column}: {value} against the pinned {pinned_row[column]}"
    assert got["online_abs_sums"].keys() == pinned["online_abs_sums"].keys()
    for name, total in got["online_abs_sums"].items():
        assert math.isclose(total, pinned["online_abs_sums"][name], rel_tol=PIN_TOLERANCE), name


def run_named(name: str, output_dir: Path, learner_process: bool = False) -> dict[str, Any]:
    if name == "one_robot":
        return fingerprint(output_dir, train(output_dir, 1, learner_process=learner_process))
    if name == "two_robots":
        return fingerprint(output_dir, train(output_dir, 2, learner_process=learner_process))
    train(output_dir, 1, stop_after=STOP_AFTER, learner_process=learner_process)
    return fingerprint(output_dir, train(output_dir, 1, learner_process=learner_process))


NAMES = ("one_robot", "two_robots", "stopped_and_resumed")


@pytest.fixture(scope="module")
def thread_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """This machine's one-robot and two-robot runs with the update thread, made once per session."""
    return {name: run_named(name, tmp_path_factory.mktemp(name)) for name in ("one_robot", "two_robots")}


@pytest.mark.parametrize("name", ("one_robot", "two_robots"))
def test_a_run_is_what_it_was(name: str, thread_runs: dict[str, dict[str, Any]]) -> None:
    assert_matches_pin(thread_runs[name], name)


# (run, learner_process) against the thread's run of the same robots: all but the references themselves.
VARIANTS = (("one_robot", True), ("two_robots", True), ("stopped_and_resumed", False), ("stopped_and_resumed", True))


@pytest.mark.parametrize(("name", "learner_process"), VARIANTS,
                         ids=[f"{name}-{'learner_process' if process else 'thread'}" for name, process in VARIANTS])
def test_a_run_is_the_threads_run_bit_for_bit(name: str, learner_process: bool, tmp_path: Path,
                                              thread_runs: dict[str, dict[str, Any]]) -> None:
    """The learner process and a stopped and resumed run change nothing, on this machine, to the bit."""
    reference = thread_runs["two_robots" if name == "two_robots" else "one_robot"]
    assert run_named(name, tmp_path, learner_process) == reference


def test_resuming_changes_nothing() -> None:
    snapshot = json.loads(SNAPSHOT.read_text())
    assert snapshot["stopped_and_resumed"] == snapshot["one_robot"]


if __name__ == "__main__":  # rewrite the snapshot after a deliberate change of behaviour
    with tempfile.TemporaryDirectory() as scratch:
        SNAPSHOT.write_text(json.dumps({name: run_named(name, Path(scratch) / name) for name in NAMES}, indent=1)
                            + "\n")

"""A training run SIGKILLed mid-episode and restarted ends bit-identical to an uninterrupted one.

Both update modes: synchronous, and async_update (gradient steps in a worker thread); and the planner
teacher labelling and taking steps (teacher_labels, teacher_mix).
"""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import train_direct_script as script
from procs import sources_env

from sar_agent.checkpoint import load_checkpoint
from sar_agent.dqn import DQNLearner
from sar_agent.envs import DirectEnv
from sar_agent.replay import ReplayJournal
from sar_agent.trainer import Runner

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "tests" / "train_direct_script.py"
EPISODES = 8
KILL_AFTER_EPISODES = 3
COMPARED = ("mode", "part", "episode", "steps", "success", "episode_return", "loss", "epsilon", "arena_seed",
            "arena_index", "final_distance")


def script_env() -> dict[str, str]:
    return sources_env(PYTHONUNBUFFERED="1")


def command(output_dir: Path, update: str) -> list[str]:
    return [sys.executable, str(SCRIPT), str(output_dir), str(EPISODES), update]


def csv_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open() as handle:
        return list(csv.DictReader(handle))


def run_in_process(output_dir: Path, update: str) -> None:
    env = DirectEnv()
    try:
        Runner(env, script.run_config(output_dir, EPISODES), script.tiny_config(update),
               log=lambda _line: None).execute()
    finally:
        env.close()


def run_to_completion(output_dir: Path, update: str) -> str:
    done = subprocess.run(command(output_dir, update), env=script_env(), capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return done.stdout


def kill_mid_episode(output_dir: Path, update: str) -> list[str]:
    """Start a run, SIGKILL it during the episode after the third checkpoint; its output lines."""
    process = subprocess.Popen(command(output_dir, update), env=script_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(line.strip() for line in process.stdout), daemon=True)
    reader.start()
    deadline, killed = time.monotonic() + 120, False
    try:
        while time.monotonic() < deadline and process.poll() is None:
            done = len(csv_rows(output_dir / "episodes.csv"))
            # In the next episode, a few steps in: between two checkpoints, with learning under way.
            if done >= KILL_AFTER_EPISODES and any(line == f"step {done} 3" for line in list(lines)):
                process.send_signal(signal.SIGKILL)
                killed = True
                break
            time.sleep(0.005)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=30)
        reader.join(timeout=10)
    assert killed and process.returncode == -signal.SIGKILL, f"not killed mid-run: {lines[-3:]}"
    return lines


def restored_learner(output_dir: Path, update: str) -> tuple[DQNLearner, dict]:
    payload = load_checkpoint(output_dir / "checkpoint.pt")
    learner = DQNLearner(script.tiny_config(update))
    learner.load_state_dict(payload["learner"], journal=ReplayJournal(output_dir / "replay"))
    return learner, payload


@pytest.fixture(scope="module", params=["sync", "async", "teacher"])
def runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    update = request.param
    uninterrupted = tmp_path_factory.mktemp("a")
    resumed = tmp_path_factory.mktemp("b")
    run_in_process(uninterrupted, update)  # same code, same seeds: a process of its own is not needed
    killed_lines = kill_mid_episode(resumed, update)
    rows_at_kill = csv_rows(resumed / "episodes.csv")
    resumed_output = run_to_completion(resumed, update)
    return {"a": uninterrupted, "b": resumed, "killed_lines": killed_lines, "rows_at_kill": rows_at_kill,
            "resumed_output": resumed_output, "update": update}


def test_kill_landed_mid_run(runs: dict) -> None:
    rows = runs["rows_at_kill"]
    assert KILL_AFTER_EPISODES <= len(rows) < EPISODES
    assert any(line.startswith(f"step {len(rows)} ") for line in runs["killed_lines"])  # was in that episode
    assert f"resumed from {runs['b'] / 'checkpoint.pt'} at episode {len(rows)}" in runs["resumed_output"]


def test_episode_logs_equal(runs: dict) -> None:
    a, b = csv_rows(runs["a"] / "episodes.csv"), csv_rows(runs["b"] / "episodes.csv")
    assert len(a) == len(b) == EPISODES
    assert [{k: r[k] for k in COMPARED} for r in b] == [{k: r[k] for k in COMPARED} for r in a]
    assert any(r["loss"] != "nan" for r in a)  # learning happened before and after the kill


def test_final_weights_bit_identical(runs: dict) -> None:
    a = load_checkpoint(runs["a"] / "checkpoint.pt")
    b = load_checkpoint(runs["b"] / "checkpoint.pt")
    assert a["next_episode"] == b["next_episode"] == EPISODES
    for network in ("online", "target"):
        assert a["learner"][network].keys() == b["learner"][network].keys()
        for name, tensor in a["learner"][network].items():
            assert torch.equal(tensor, b["learner"][network][name]), f"{network}.{name}"
    for index, state in a["learner"]["optimizer"]["state"].items():
        for key, value in state.items():
            assert torch.equal(value, b["learner"]["optimizer"]["state"][index][key]), (index, key)
    assert a["learner"]["counters"] == b["learner"]["counters"]
    assert torch.equal(a["learner"]["torch_rng"], b["learner"]["torch_rng"])
    assert a["learner"]["act_rng"] == b["learner"]["act_rng"]


def test_replay_journal_restores_identically(runs: dict) -> None:
    learner_a, payload_a = restored_learner(runs["a"], runs["update"])
    learner_b, _ = restored_learner(runs["b"], runs["update"])
    replay_a, replay_b = learner_a.replay, learner_b.replay
    assert replay_a.full and len(replay_a) == replay_a.capacity  # the ring wrapped: segments were retired
    assert (replay_a.pos, replay_a.total_added) == (replay_b.pos, replay_b.total_added)
    for name in replay_a.storage_fields:
        np.testing.assert_array_equal(getattr(replay_a, name), getattr(replay_b, name), err_msg=name)
    if runs["update"] == "teacher":  # the planner labelled the steps, and took some of them
        labels = replay_a.teacher_actions
        assert (labels >= 0).mean() > 0.9 and (labels == replay_a.actions).mean() > 0.4
    assert replay_a.rng.bit_generator.state == replay_b.rng.bit_generator.state
    assert replay_a.total_added == sum(r["steps"] for r in payload_a["records"])
    segments = sorted(p.name for p in (runs["b"] / "replay").iterdir())
    assert segments == sorted(p.name for p in (runs["a"] / "replay").iterdir())
    assert not any(name.endswith(".tmp") for name in segments)
    # Restoring is repeatable: it does not consume the journal.
    again, _ = restored_learner(runs["b"], runs["update"])
    np.testing.assert_array_equal(again.replay.observations, replay_b.observations)

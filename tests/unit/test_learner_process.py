"""The learner in a process of its own: shared tensors, supervision, and a run that loses its learner.

That a run with ``learner_process`` is the same as one without (episodes and weights, resumed or
not, one robot or two) is pinned in test_behaviour_pin.py.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest
import torch
from test_behaviour_pin import EPISODES, assert_matches_pin, dqn, fingerprint

from sar_agent.dqn import DQNLearner
from sar_agent.dqn import learner_process as learner_process_module
from sar_agent.dqn.learner_process import LearnerLost
from sar_agent.dqn.shared_tensors import TensorSlot, same_shapes
from sar_agent.envs import DirectEnv
from sar_agent.run.hooks import RunHooks
from sar_agent.trainer import RunConfig, Runner, StepRecord

from configs import config_named


def test_a_slot_holds_named_tensors_both_sides_see() -> None:
    tensors = {"images": torch.arange(24, dtype=torch.uint8).reshape(2, 3, 4), "rewards": torch.ones(5)}
    slot = TensorSlot.create(tensors)
    other = TensorSlot.attach(slot.layout)
    try:
        slot.write(tensors)
        assert torch.equal(other.tensors["images"], tensors["images"])
        other.tensors["rewards"][2] = 7.0
        assert slot.tensors["rewards"][2] == 7.0
        assert same_shapes(slot.layout, tensors)
        assert not same_shapes(slot.layout, {**tensors, "rewards": torch.ones(6)})
    finally:
        other.close()
        slot.close()


def _fed_learner(learner_process: bool) -> DQNLearner:
    learner = DQNLearner(config_named("strong", learning_starts=8, batch_size=4, buffer_size=64),
                         learner_process=learner_process)
    rng = np.random.default_rng(0)
    shape = learner.cfg.observation_shape
    for step in range(12):
        learner.observe(rng.integers(0, 255, shape, dtype=np.uint8), step % 5, 1.0,
                        rng.integers(0, 255, shape, dtype=np.uint8), False, False)
    return learner


def test_updates_in_the_process_equal_the_thread_ones_and_the_state_comes_back() -> None:
    results = []
    for in_process in (False, True):
        learner = _fed_learner(in_process)
        try:
            for _ in range(3):
                learner.background.start(learner.train_step, learner.sample_batch())
                learner.settle()
            state = learner.state_dict()
            results.append((state["online"], state["optimizer"]["state"], learner.gradient_steps,
                            learner.updates.take()))
        finally:
            learner.close()
    (thread_online, thread_adam, thread_steps, thread_measured), (process_online, process_adam, process_steps,
                                                                  process_measured) = results
    assert thread_steps == process_steps == 3
    assert thread_measured == process_measured and process_measured.updates == 3  # what TensorBoard shows
    for name, tensor in thread_online.items():
        assert torch.equal(tensor, process_online[name]), name
    for index, moments in thread_adam.items():
        for key, value in moments.items():
            assert torch.equal(value, process_adam[index][key]), (index, key)


def test_a_killed_learner_is_reported() -> None:
    learner = _fed_learner(True)
    try:
        learner.background.start(learner.train_step, learner.sample_batch())
        learner.settle()
        pid = learner.background.pid
        os.kill(pid, signal.SIGKILL)
        learner.background._process.wait(timeout=10)  # the kill has landed
        with pytest.raises(LearnerLost, match="exited with code -9"):
            learner.background.start(learner.train_step, learner.sample_batch())
    finally:
        learner.background.restart()
        learner.close()


def test_a_learner_that_stops_answering_is_killed(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(learner_process_module, "ANSWER_TIMEOUT_S", 1.0)
    learner = _fed_learner(True)
    try:
        learner.background.start(learner.train_step, learner.sample_batch())
        learner.settle()
        os.kill(learner.background.pid, signal.SIGSTOP)
        learner.background.start(learner.train_step, learner.sample_batch())
        with pytest.raises(LearnerLost, match="did not answer"):
            learner.settle()
    finally:
        learner.background.restart()
        learner.close()


class _KillLearner(RunHooks):
    """SIGKILLs the learner process at the given (episode, step)s, once each."""

    def __init__(self, when: set[tuple[int, int]]) -> None:
        self.when = set(when)
        self.runner: Runner | None = None
        self.kills = 0

    def on_step(self, record: StepRecord) -> None:
        key = (record.episode, record.step)
        pid = self.runner.learner.background.pid if self.runner and self.runner.learner else None
        if key in self.when and pid is not None:
            self.when.discard(key)
            os.kill(pid, signal.SIGKILL)
            self.kills += 1


def _train(output_dir: Path, hooks: _KillLearner) -> Runner:
    env = DirectEnv()
    try:
        runner = Runner(env, RunConfig(episodes=EPISODES, episodes_per_part=4, max_steps=40, output_dir=output_dir,
                                       learner_process=True), dqn(), hooks=hooks, log=lambda _line: None)
        hooks.runner = runner
        runner.execute()
        return runner
    finally:
        env.close()


def test_a_run_whose_learner_is_killed_goes_on_from_its_checkpoint_and_ends_the_same(tmp_path: Path) -> None:
    hooks = _KillLearner({(2, 30), (4, 25)})
    runner = _train(tmp_path, hooks)
    assert hooks.kills == 2
    assert len(runner.faults["learner_restarts"]) == 2
    uninterrupted = _train(tmp_path / "uninterrupted", _KillLearner(set()))
    got = fingerprint(tmp_path, runner)
    assert got == fingerprint(tmp_path / "uninterrupted", uninterrupted)
    assert_matches_pin(got, "one_robot")


def test_a_learner_lost_again_and_again_stops_the_run(tmp_path: Path) -> None:
    hooks = _KillLearner({(2, step) for step in range(21, 40)})
    with pytest.raises(RuntimeError, match="lost 4 times"):
        _train(tmp_path, hooks)

"""launch_scripts.experiments.replays.OutcomeSpread: how much of a greedy rate replicas of one evaluation share."""

from __future__ import annotations

import math

import pytest

from launch_scripts.experiments.replays import OutcomeSpread, WheelNoiseEnv
from sar_agent.envs import DirectEnv
from sar_agent.task import ACTIONS
from sar_msgs_py.epuck import WheelSpeeds


def test_spread_of_two_replicas_by_hand() -> None:
    spread = OutcomeSpread.of([[1, 1, 0, 0], [1, 0, 0, 1]])
    assert spread.arenas == 4
    assert spread.replica_rates == [0.5, 0.5]
    assert spread.arena_counts == [2, 1, 0, 1]
    assert spread.arena_frequencies == [1.0, 0.5, 0.0, 0.5]
    assert spread.undecided_indices == [1, 3]
    assert spread.mean_rate == 0.5
    assert spread.undecided_arenas == 2
    assert spread.perturbation_se == pytest.approx(math.sqrt(0.25 + 0.25) / 4)
    assert spread.binomial_se == pytest.approx(math.sqrt(0.25 / 4))


def test_replicas_that_agree_leave_no_perturbation_error() -> None:
    spread = OutcomeSpread.of([[True, False, True]] * 3)
    assert spread.undecided_arenas == 0 and spread.perturbation_se == 0.0
    assert spread.mean_rate == pytest.approx(2 / 3) and spread.binomial_se > 0.0


@pytest.mark.parametrize("bad", [[], [[]], [[1, 0], [1]]])
def test_ragged_or_empty_outcomes_are_refused(bad: list) -> None:
    with pytest.raises(ValueError, match="same N >= 1 arenas"):
        OutcomeSpread.of(bad)


# --- WheelNoiseEnv (eval_noise.py) -------------------------------------------------------------
ACTION_SEQUENCE = [0, 1, 0, 3, 2, 0, 4, 0]


def rollout(env: DirectEnv, actions: list[int]) -> None:
    for action in actions:
        env.step(action)


@pytest.mark.parametrize("bad", [-1e-9, 0.2, math.nan, math.inf])
def test_wheel_noise_is_checked(bad: float) -> None:
    with pytest.raises(ValueError, match="wheel_noise must be in"):
        WheelNoiseEnv(bad)


def commanded_speeds(env: DirectEnv, monkeypatch: pytest.MonkeyPatch, seed: int) -> list[tuple[float, float]]:
    """The wheel speeds the world is asked for over ACTION_SEQUENCE after reset(seed)."""
    sent: list[tuple[float, float]] = []
    env.reset(seed=seed)
    world_step = env._world.step

    def spy(speeds: WheelSpeeds) -> None:
        sent.append((speeds.left, speeds.right))
        world_step(speeds)

    monkeypatch.setattr(env._world, "step", spy)
    rollout(env, ACTION_SEQUENCE)
    monkeypatch.undo()
    return sent


def test_wheel_noise_scales_down_within_its_bound_and_follows_the_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    noise = 0.05
    env = WheelNoiseEnv(noise)
    try:
        first = commanded_speeds(env, monkeypatch, seed=4)
        again = commanded_speeds(env, monkeypatch, seed=4)
        other = commanded_speeds(env, monkeypatch, seed=5)
    finally:
        env.close()
    exact = [(ACTIONS[a].wheels.left, ACTIONS[a].wheels.right) for a in ACTION_SEQUENCE]
    for speeds, wanted in zip(first, exact):
        for got, want in zip(speeds, wanted):
            factor = got / want
            assert 1.0 - noise <= factor <= 1.0 and factor != 1.0  # never above the motor limit
    assert first == again and first != other  # Gymnasium seeding: reset(seed=...) fixes the draws


def test_no_wheel_noise_sends_the_action_table_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    env = WheelNoiseEnv(0.0)
    try:
        assert commanded_speeds(env, monkeypatch, seed=4) == [(ACTIONS[a].wheels.left, ACTIONS[a].wheels.right)
                                                             for a in ACTION_SEQUENCE]
    finally:
        env.close()

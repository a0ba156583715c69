"""Failure modes of an evaluation episode (launch_scripts.experiments.failures)."""

from __future__ import annotations

import pytest

from launch_scripts.experiments.failures import (
    PINNED,
    PUSHING,
    REACHED,
    TURN_ACTIONS,
    TURNING,
    WANDERING,
    FailureCriteria,
    classify_episode,
    count_modes,
)
from sar_agent.task import ACTIONS

FORWARD, TURN_LEFT, TURN_RIGHT = 0, 3, 4


def test_turn_actions_are_the_two_turns_on_the_spot() -> None:
    assert TURN_ACTIONS == {TURN_LEFT, TURN_RIGHT}
    assert {ACTIONS[i].name for i in TURN_ACTIONS} == {"turn_left", "turn_right"}


def test_success_is_reached_whatever_the_motion() -> None:
    assert classify_episode(True, [FORWARD] * 30, [(0.0, 0.0)] * 30) == REACHED


def test_one_driving_action_without_motion_is_pushing() -> None:
    assert classify_episode(False, [1] * 5 + [FORWARD] * 20, [(0.5, 0.5)] * 25) == PUSHING


def test_only_turns_is_turning_even_if_the_robot_drifts() -> None:
    actions = [TURN_LEFT, TURN_RIGHT, TURN_RIGHT, TURN_LEFT] * 6
    positions = [(0.01 * i, 0.0) for i in range(len(actions))]
    assert classify_episode(False, actions, positions) == TURNING


def test_mixed_actions_in_place_are_pinned_and_driving_is_wandering() -> None:
    actions = [FORWARD, TURN_LEFT] * 10
    assert classify_episode(False, actions, [(0.2, 0.2)] * 20) == PINNED
    assert classify_episode(False, actions, [(0.06 * i, 0.0) for i in range(20)]) == WANDERING
    assert classify_episode(False, [FORWARD] * 20, [(0.06 * i, 0.0) for i in range(20)]) == WANDERING


def test_only_the_window_counts() -> None:
    actions = [TURN_LEFT] * 50 + [FORWARD] * 10
    positions = [(0.0, 0.0)] * 60
    assert classify_episode(False, actions, positions, FailureCriteria(window=10)) == PUSHING
    assert classify_episode(False, actions, positions, FailureCriteria(window=20)) == PINNED


def test_inputs_must_line_up_and_counts_cover_every_mode() -> None:
    with pytest.raises(ValueError, match="positions"):
        classify_episode(False, [FORWARD], [])
    assert classify_episode(False, [], []) == WANDERING
    assert count_modes([REACHED, PUSHING, REACHED]) == {REACHED: 2, PUSHING: 1, TURNING: 0, PINNED: 0, WANDERING: 0}

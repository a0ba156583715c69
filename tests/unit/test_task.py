"""The rescue task from poses only: paper eq. 3 reward, success, truncation and the action table."""

from __future__ import annotations

import math

import pytest

from sar_agent.task import (
    ACTIONS,
    AUX_TARGET_NAMES,
    EpisodeTracker,
    StallCriteria,
    TaskConfig,
    progress_reward,
    stalled,
    victim_targets,
)
from sar_msgs_py.epuck import MAX_WHEEL_SPEED, wheels_to_twist

VICTIM = (0.0, 0.0)
CONTROL_PERIOD = 0.5  # s, SimConfig's default


# --- reward (paper eq. 3: 100 * (last_d - d)) ------------------------------------------------
@pytest.mark.parametrize(("last", "now", "expected"), [
    (1.0, 0.8, 20.0),  # got 0.2 m closer
    (0.8, 1.0, -20.0),  # moved 0.2 m away
    (0.5, 0.5, 0.0),
    (1.9762, 1.9262, 5.0),
])
def test_progress_reward_is_paper_eq3(last: float, now: float, expected: float) -> None:
    assert progress_reward(last, now) == pytest.approx(expected)


def test_progress_reward_sign_and_scale() -> None:
    assert progress_reward(1.0, 0.99) > 0.0  # closer: positive
    assert progress_reward(0.99, 1.0) < 0.0  # farther: negative
    assert progress_reward(1.0, 0.9, scale=10.0) == pytest.approx(1.0)
    assert progress_reward(1.0, 0.9) == pytest.approx(100.0 * 0.1)


def test_tracker_rewards_sum_to_total_progress() -> None:
    tracker = EpisodeTracker(TaskConfig(), (1.0, 0.0), VICTIM)
    assert tracker.distance == pytest.approx(1.0)
    path = [(0.9, 0.0), (0.95, 0.0), (0.6, 0.0), (0.6, 0.3)]
    rewards = []
    last = 1.0
    for xy in path:
        outcome = tracker.update(xy, VICTIM)
        now = math.dist(xy, VICTIM)
        assert outcome.reward == pytest.approx(100.0 * (last - now))
        assert outcome.distance == pytest.approx(now)
        rewards.append(outcome.reward)
        last = now
    assert tracker.steps == len(path)
    assert tracker.total_reward == pytest.approx(sum(rewards))
    assert tracker.total_reward == pytest.approx(100.0 * (1.0 - last))  # telescopes


def test_tracker_uses_configured_reward_scale() -> None:
    tracker = EpisodeTracker(TaskConfig(reward_scale=1.0), (1.0, 0.0), VICTIM)
    assert tracker.update((0.5, 0.0), VICTIM).reward == pytest.approx(0.5)


# --- success and truncation ------------------------------------------------------------------
def test_success_exactly_at_reach_distance() -> None:
    config = TaskConfig(reach_distance=0.15)
    tracker = EpisodeTracker(config, (1.0, 0.0), VICTIM)
    outcome = tracker.update((0.15, 0.0), VICTIM)  # math.dist gives exactly 0.15
    assert outcome.distance == 0.15
    assert outcome.success and tracker.success
    assert not outcome.truncated


def test_no_success_just_outside_reach_distance() -> None:
    tracker = EpisodeTracker(TaskConfig(reach_distance=0.15), (1.0, 0.0), VICTIM)
    outcome = tracker.update((math.nextafter(0.15, 1.0), 0.0), VICTIM)
    assert not outcome.success and not tracker.success


def test_success_is_per_step_not_sticky() -> None:
    tracker = EpisodeTracker(TaskConfig(), (1.0, 0.0), VICTIM)
    assert tracker.update((0.1, 0.0), VICTIM).success
    assert not tracker.update((0.5, 0.0), VICTIM).success


def test_truncation_exactly_at_max_steps() -> None:
    tracker = EpisodeTracker(TaskConfig(max_steps=3), (1.0, 0.0), VICTIM)
    outcomes = [tracker.update((1.0, 0.0), VICTIM) for _ in range(3)]
    assert [o.truncated for o in outcomes] == [False, False, True]
    assert not any(o.success for o in outcomes)
    assert tracker.steps == 3


def test_success_on_the_last_step_is_not_truncation() -> None:
    tracker = EpisodeTracker(TaskConfig(max_steps=2), (1.0, 0.0), VICTIM)
    assert not tracker.update((0.5, 0.0), VICTIM).truncated
    last = tracker.update((0.05, 0.0), VICTIM)
    assert last.success and not last.truncated


def test_episode_starting_within_reach_counts_as_success() -> None:
    assert EpisodeTracker(TaskConfig(), (0.1, 0.0), VICTIM).success
    assert not EpisodeTracker(TaskConfig(), (1.0, 0.0), VICTIM).success


@pytest.mark.parametrize("kwargs", [{"reach_distance": 0.0}, {"reach_distance": -0.1}, {"max_steps": 0},
                                    {"max_steps": -5}])
def test_task_config_rejects_nonsense(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        TaskConfig(**kwargs)


def test_task_config_defaults() -> None:
    config = TaskConfig()
    assert config.reward_scale == 100.0
    assert config.max_steps == 1000  # training limit of the paper
    assert config.reach_distance == 0.15


# --- the action table ------------------------------------------------------------------------
def by_name() -> dict:
    return {a.name: a.wheels for a in ACTIONS}


def test_five_distinct_actions() -> None:
    assert len(ACTIONS) == 5
    assert set(by_name()) == {"forward", "forward_left", "forward_right", "turn_left", "turn_right"}
    assert len({(a.wheels.left, a.wheels.right) for a in ACTIONS}) == 5


def test_wheel_speeds_within_motor_limit() -> None:
    for action in ACTIONS:
        assert abs(action.wheels.left) <= MAX_WHEEL_SPEED
        assert abs(action.wheels.right) <= MAX_WHEEL_SPEED
        assert math.isfinite(action.wheels.left) and math.isfinite(action.wheels.right)


def test_forward_drives_straight_at_full_speed() -> None:
    wheels = by_name()["forward"]
    assert wheels.left == wheels.right == MAX_WHEEL_SPEED
    linear, angular = wheels_to_twist(wheels)
    assert linear > 0 and angular == 0.0


def test_turning_actions_turn_the_documented_way() -> None:
    actions = by_name()
    # Left turns: the right wheel is faster, yaw rate positive (REP 103: z up, counter-clockwise).
    for name in ("forward_left", "turn_left"):
        assert actions[name].right > actions[name].left, name
        assert wheels_to_twist(actions[name])[1] > 0, name
    for name in ("forward_right", "turn_right"):
        assert actions[name].left > actions[name].right, name
        assert wheels_to_twist(actions[name])[1] < 0, name
    # Arcs still drive forward; turns on the spot do not translate.
    assert wheels_to_twist(actions["forward_left"])[0] > 0
    assert wheels_to_twist(actions["forward_right"])[0] > 0
    assert wheels_to_twist(actions["turn_left"])[0] == 0.0
    assert wheels_to_twist(actions["turn_right"])[0] == 0.0


def test_left_and_right_are_mirror_images() -> None:
    actions = by_name()
    for left, right in (("forward_left", "forward_right"), ("turn_left", "turn_right")):
        assert (actions[left].left, actions[left].right) == (actions[right].right, actions[right].left)


def test_documented_distances_per_control_period() -> None:
    """task.py: forward 6.3 cm; an arc 4.7 cm while turning 35 deg (ideal kinematics, 0.5 s)."""
    actions = by_name()
    linear, angular = wheels_to_twist(actions["forward"])
    assert linear * CONTROL_PERIOD == pytest.approx(0.063, abs=0.001)
    linear, angular = wheels_to_twist(actions["forward_left"])
    assert linear * CONTROL_PERIOD == pytest.approx(0.047, abs=0.001)
    assert math.degrees(angular * CONTROL_PERIOD) == pytest.approx(35.0, abs=1.0)


def test_turn_on_the_spot_is_35_degrees_as_documented() -> None:
    _, angular = wheels_to_twist(by_name()["turn_left"])
    assert math.degrees(angular * CONTROL_PERIOD) == pytest.approx(34.6, abs=0.5)


# --- stalls (a step that left the robot where it was) -------------------------------------------
@pytest.mark.parametrize(("after", "expected"), [
    ((0.063, 0.0, 0.0), False),  # a free forward step
    ((0.0, 0.0, 0.6), False),  # a free turn on the spot (35 deg)
    ((0.0, 0.0, -0.6), False),
    ((0.0, 0.0, 0.0), True),  # did not move at all
    ((0.004, -0.003, 0.02), True),  # contact jitter against a box
    ((0.012, 0.0, 0.0), False),  # slid along the box: it moves
    ((0.0, 0.0, 0.12), False),  # pivoted on a corner: it turns
])
def test_stalled_means_neither_moved_nor_turned(after: tuple[float, float, float], expected: bool) -> None:
    assert stalled((0.0, 0.0, 0.0), after) is expected


def test_stalled_wraps_the_heading() -> None:
    assert stalled((1.0, 1.0, math.pi - 0.01), (1.0, 1.0, -math.pi + 0.01))  # 0.02 rad across +-pi
    assert not stalled((1.0, 1.0, math.pi - 0.3), (1.0, 1.0, -math.pi + 0.3))


def test_stall_thresholds_are_well_under_a_free_step() -> None:
    """Every action moves or turns the robot several times the thresholds when nothing blocks it."""
    criteria = StallCriteria()
    for action in ACTIONS:
        linear, angular = wheels_to_twist(action.wheels)
        moved = abs(linear) * CONTROL_PERIOD >= 4 * criteria.min_displacement
        turned = abs(angular) * CONTROL_PERIOD >= 4 * criteria.min_rotation
        assert moved or turned, action.name


# --- auxiliary targets: where the victim is, from the robot -----------------------------------
@pytest.mark.parametrize(("pose", "victim", "expected"), [
    ((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0, 0.5, 1.0)),  # straight ahead, 1 m
    ((0.0, 0.0, 0.0), (0.0, 1.0), (0.0, 1.0, 0.5, 0.0)),  # 90 deg to the left (REP 103: y left)
    ((0.0, 0.0, math.pi / 2), (0.0, 1.0), (1.0, 0.0, 0.5, 1.0)),  # facing it after a quarter turn
    ((1.0, 1.0, math.pi), (0.0, 1.0 - math.tan(0.4)), (math.cos(0.4), math.sin(0.4), 1 / math.cos(0.4) / 2, 1.0)),
    ((1.0, 1.0, math.pi), (0.0, 1.0 - math.tan(0.43)), (math.cos(0.43), math.sin(0.43), 1 / math.cos(0.43) / 2, 0.0)),
])
def test_victim_targets_bearing_distance_and_view_cone(pose: tuple[float, float, float],
                                                       victim: tuple[float, float],
                                                       expected: tuple[float, ...]) -> None:
    # The e-puck's horizontal field of view is 0.84 rad: 0.4 rad off the axis is inside, 0.43 outside.
    assert victim_targets(pose, victim) == pytest.approx(expected, abs=1e-9)
    assert len(expected) == len(AUX_TARGET_NAMES)


def test_victim_targets_are_unknown_without_ground_truth() -> None:
    assert all(math.isnan(v) for v in victim_targets(None, (0.0, 0.0)))
    assert all(math.isnan(v) for v in victim_targets((0.0, 0.0, 0.0), None))

"""The planner teacher (sar_agent.planner) and who acts when (sar_agent.teaching), without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sar_agent.baseline import victim_in_view
from sar_agent.envs import DirectEnv
from sar_agent.planner import PlannerConfig, PlannerTeacher, _rollout
from sar_agent.presets import make_config
from sar_agent.task import ACTIONS
from sar_agent.teaching import ArenaMismatch, Teachers, teacher_mix_at
from sar_msgs_py import epuck
from sar_sim.arena import ArenaLayout, Obstacle, generate_arena
from sar_sim.config import ArenaConfig

FORWARD, FORWARD_LEFT, FORWARD_RIGHT, TURN_LEFT, TURN_RIGHT = range(len(ACTIONS))
FRAME = np.zeros((39, 52, 3), dtype=np.uint8)  # a camera frame without the victim


def open_arena(victim: tuple[float, float], obstacles: tuple[Obstacle, ...] = ()) -> ArenaLayout:
    return ArenaLayout(0, 0, victim, (0.0, 0.0), 0.0, obstacles)


@pytest.mark.parametrize("changes", [{"resolution": 0.0}, {"resolution": 0.5}, {"near_cost": 0.5},
                                     {"near_cost": 200.0}, {"horizon": 0}, {"horizon": 4}, {"heading_weight": -1.0},
                                     {"clearance": -0.01}, {"blocked_margin": -0.01}, {"control_period": 0.0}])
def test_config_rejects_nonsense(changes: dict) -> None:
    with pytest.raises(ValueError):
        PlannerConfig(**changes)


def test_rollout_is_the_differential_drive_arc() -> None:
    x, y, yaw = _rollout((0.0, 0.0, 0.0), FORWARD, 0.5)
    assert (x, y, yaw) == pytest.approx((epuck.MAX_LINEAR_SPEED * 0.5, 0.0, 0.0))
    _, _, turned = _rollout((0.0, 0.0, 0.0), TURN_LEFT, 0.5)
    assert turned == pytest.approx(math.radians(35), abs=0.02)  # the action table's 35 deg
    x, y, yaw = _rollout((0.0, 0.0, 0.0), FORWARD_RIGHT, 0.5)
    assert x > 0 and y < 0 and yaw < 0


def test_cost_to_go_is_the_distance_in_open_space() -> None:
    teacher = PlannerTeacher()
    teacher.reset(open_arena((-0.5, 0.0)))
    assert teacher.cost_at(-0.5, 0.0) == 0.0
    # 8-neighbour paths overestimate a straight line by at most ~8 %.
    assert 0.9 - 0.1 <= teacher.cost_at(0.5, 0.0) <= (1.0 - 0.1) * 1.09


@pytest.mark.parametrize("yaw, expected", [(math.pi, {FORWARD}), (0.0, {TURN_LEFT, TURN_RIGHT}),
                                           (math.pi / 2, {TURN_LEFT, FORWARD_LEFT}),
                                           (-math.pi / 2, {TURN_RIGHT, FORWARD_RIGHT})])
def test_heads_for_the_victim(yaw: float, expected: set[int]) -> None:
    teacher = PlannerTeacher()
    teacher.reset(open_arena((-0.6, 0.0)))
    assert teacher.act((0.4, 0.0, yaw)) in expected


def test_goes_around_a_box_in_the_way() -> None:
    """A box square on the straight line: the way costs more than the straight distance, and the
    robot never drives its centre into the box grown by its radius."""
    box = Obstacle(0.0, 0.0, 0.0, 0.1)
    teacher = PlannerTeacher()
    teacher.reset(open_arena((-0.5, 0.0), (box,)))
    assert teacher.cost_at(0.5, 0.0) > 0.9 + 0.05  # in open space: exactly 0.9 along a grid axis
    pose = (0.5, 0.0, math.pi)
    for _ in range(40):
        pose = _rollout(pose, teacher.act(pose), 0.5)
        assert max(abs(pose[0]), abs(pose[1])) > 0.05 + epuck.BODY_RADIUS - 0.005
        if math.dist(pose[:2], (-0.5, 0.0)) <= 0.15:
            break
    assert math.dist(pose[:2], (-0.5, 0.0)) <= 0.15


def test_never_pushes_into_a_box_it_is_pressed_against() -> None:
    """Facing a box face at contact, with the victim right behind it: the way down the cost to go
    is straight through, but the only steps that do not push are turns."""
    box = Obstacle(0.0, 0.0, 0.0, 0.1)
    teacher = PlannerTeacher()
    teacher.reset(open_arena((-0.2, 0.0), (box,)))
    contact = (0.05 + epuck.BODY_RADIUS + 0.001, 0.0, math.pi)
    assert teacher.depth_at(*contact[:2]) == pytest.approx(-0.001, abs=0.003)
    assert teacher.score(contact, (FORWARD, FORWARD)) == math.inf
    assert teacher.act(contact) in {TURN_LEFT, TURN_RIGHT}


@pytest.mark.parametrize("layout", ["paper", "anywhere"])
def test_reaches_the_victim_in_the_simulator(layout: str) -> None:
    """The ceiling every learner is measured against: the planner on the true map, through physics."""
    env, teacher = DirectEnv(), PlannerTeacher()
    try:
        for index in range(3):
            _, info = env.reset(options={"arena_seed": 1_000_000, "arena_index": index, "layout": layout})
            teacher.reset(generate_arena(ArenaConfig(), 1_000_000, index, layout))
            for _ in range(150):
                _, _, terminated, truncated, info = env.step(teacher.act(info["pose"]))
                if terminated or truncated:
                    break
            assert terminated, f"arena {index} of {layout}: not reached in 150 steps"
    finally:
        env.close()


def test_teacher_mix_falls_to_zero() -> None:
    cfg = make_config("paper", teacher="planner", teacher_mix=0.6, teacher_mix_episodes=100)
    assert [teacher_mix_at(e, cfg) for e in (0, 50, 100, 500)] == pytest.approx([0.6, 0.3, 0.0, 0.0])
    assert teacher_mix_at(0, make_config("paper")) == 0.0


@pytest.mark.parametrize("changes", [{"teacher": "oracle"}, {"teacher_labels": True},
                                     {"teacher": "planner", "teacher_mix": 0.5},
                                     {"teacher": "planner", "teacher_mix_episodes": 10},
                                     {"teacher": "planner", "teacher_mix": 1.5, "teacher_mix_episodes": 10},
                                     {"teacher": "planner", "teacher_labels_in_view": True}])
def test_config_refuses_teachers_it_cannot_have(changes: dict) -> None:
    with pytest.raises(ValueError):
        make_config("paper", **changes)


def test_teachers_refuse_an_arena_the_simulator_did_not_build() -> None:
    cfg = make_config("paper", teacher="planner", teacher_labels=True)
    teachers = Teachers(1, baseline_mode=False, training=True, cfg=cfg)
    layout = generate_arena(ArenaConfig(), 3, 4, "anywhere")
    teachers.begin(0, True, False, (3, 4, "anywhere"), layout.victim_xy)
    assert teachers.planner_label(0, True, (*layout.agent_xy, layout.agent_yaw), FRAME) in range(len(ACTIONS))
    assert teachers.planner_label(0, False, (*layout.agent_xy, layout.agent_yaw), FRAME) == -1  # not in validation
    assert teachers.planner_label(0, True, None, FRAME) == -1  # no pose, no label
    with pytest.raises(ArenaMismatch, match="other arenas"):
        teachers.begin(0, True, False, (3, 4, "paper"), layout.victim_xy)


def test_labels_in_view_keep_only_the_steps_whose_frame_shows_the_victim() -> None:
    env = DirectEnv()
    try:
        obs, info = env.reset(seed=0, options={"arena_seed": 0, "arena_index": 1, "layout": "anywhere"})
        frames = [obs]
        for _ in range(60):  # turning on the spot: the victim comes into view and leaves it
            obs, *_ = env.step(3)  # turn_left
            frames.append(obs)
    finally:
        env.close()
    every = Teachers(1, False, True, make_config("paper", teacher="planner", teacher_labels=True))
    in_view = Teachers(1, False, True, make_config("paper", teacher="planner", teacher_labels=True,
                                                   teacher_labels_in_view=True))
    kept = [in_view.stored_label(2, frame) for frame in frames]
    assert {every.stored_label(2, frame) for frame in frames} == {2}
    assert set(kept) == {2, -1}  # some frames show the victim, some do not
    assert [label == 2 for label in kept] == [victim_in_view(frame) for frame in frames]
    assert in_view.stored_label(-1, frames[0]) == -1


def test_mixing_draws_are_a_function_of_the_step() -> None:
    cfg = make_config("paper", teacher="planner", teacher_mix=0.5, teacher_mix_episodes=10)
    teachers = Teachers(1, baseline_mode=False, training=True, cfg=cfg)
    first = [teachers.planner_takes(2, step) for step in range(200)]
    assert first == [teachers.planner_takes(2, step) for step in range(200)]
    assert 0.25 < np.mean(first) < 0.55  # beta at episode 2 is 0.4
    assert not any(teachers.planner_takes(10, step) for step in range(50))


def test_nothing_is_built_that_the_run_does_not_use() -> None:
    plain = Teachers(2, baseline_mode=False, training=True, cfg=make_config("paper"))
    assert not plain.baseline_drives and not plain.planner_needed
    assert Teachers(2, baseline_mode=True, training=False, cfg=make_config("paper")).baseline_drives
    demos = Teachers(1, False, True, make_config("paper", demo_episodes=2, teacher="planner"))
    assert demos.planner_needed and not demos.baseline_drives


def test_only_the_two_turns_turn_on_the_spot() -> None:
    assert [action.name for action in ACTIONS if action.turns_on_the_spot] == ["turn_left", "turn_right"]


def test_a_stuck_robot_is_told_to_turn_on_the_spot() -> None:
    teacher = PlannerTeacher()
    teacher.reset(open_arena((-0.6, 0.0)))
    assert teacher.act((0.4, 0.0, math.pi)) == FORWARD
    assert teacher.act((0.4, 0.0, math.pi), turn_only=True) in (TURN_LEFT, TURN_RIGHT)


@pytest.mark.parametrize("teacher", ["planner", "search"])
def test_with_teacher_escape_a_step_that_did_not_move_the_robot_is_labelled_a_turn(teacher: str) -> None:
    layout = generate_arena(ArenaConfig(), 3, 4, "anywhere")
    pose = (*layout.agent_xy, layout.agent_yaw)
    moved = (pose[0] + 0.03, pose[1], pose[2])
    labels = {}
    for escape in (False, True):
        cfg = make_config("paper", teacher=teacher, teacher_labels=True, teacher_escape=escape)
        teachers = Teachers(1, baseline_mode=False, training=True, cfg=cfg)
        teachers.begin(0, True, False, (3, 4, "anywhere"), layout.victim_xy)
        labels[escape] = [teachers.planner_label(0, True, p, FRAME) for p in (pose, moved, moved, moved)]
        teachers.begin(0, True, False, (3, 4, "anywhere"), layout.victim_xy)  # a new episode forgets the last pose
        labels[escape].append(teachers.planner_label(0, True, moved, FRAME))
    assert labels[True][:2] == labels[False][:2]  # the robot moved (or its episode just began)
    assert all(ACTIONS[label].turns_on_the_spot for label in labels[True][2:4])  # it did not move
    assert labels[True][4] == labels[False][4]


def test_teacher_escape_needs_labels_or_mixing() -> None:
    with pytest.raises(ValueError, match="teacher_escape"):
        make_config("paper", teacher="planner", teacher_escape=True)

"""The search teacher (sar_agent.search_teacher): the true map, but the victim only once in sight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sar_agent.envs import DirectEnv
from sar_agent.planner import PlannerTeacher
from sar_agent.presets import make_config
from sar_agent.search_teacher import TURN_LEFT, SearchConfig, SearchTeacher
from sar_agent.task import ACTIONS
from sar_agent.teaching import Teachers
from sar_sim.arena import ArenaLayout, Obstacle, generate_arena
from sar_sim.config import ArenaConfig

BLANK = np.full((39, 52, 3), 128, dtype=np.uint8)  # grey: no victim in the frame
WALL_OF_BOXES = tuple(Obstacle(0.0, y, 0.0, 0.1) for y in np.arange(-0.95, 1.0, 0.1))


def arena(victim: tuple[float, float], obstacles: tuple[Obstacle, ...] = (), agent_yaw: float = 0.0) -> ArenaLayout:
    return ArenaLayout(0, 0, victim, (0.5, 0.0), agent_yaw, obstacles)


@pytest.mark.parametrize("changes", [{"look_turns": -1}, {"waypoint_steps": 0}, {"sight_range": 0.0},
                                     {"view_range": -1.0}, {"cell": 0.0}, {"half_fov": 0.0},
                                     {"half_fov": 4.0}, {"free_margin": -0.1}, {"reach_radius": 0.0}])
def test_config_rejects_nonsense(changes: dict) -> None:
    with pytest.raises(ValueError):
        SearchConfig(**changes)


def test_a_victim_in_sight_is_headed_for_as_the_planner_would() -> None:
    layout = arena((-0.5, 0.0), agent_yaw=math.pi)  # 1 m ahead, nothing between
    teacher, planner = SearchTeacher(), PlannerTeacher()
    teacher.reset(layout)
    planner.reset(layout)
    pose = (0.5, 0.0, math.pi)
    assert teacher.act(pose, BLANK) == planner.act(pose)
    assert teacher.victim_found


def test_it_looks_around_first_when_the_victim_is_out_of_sight() -> None:
    teacher = SearchTeacher()
    teacher.reset(arena((-0.5, 0.0), agent_yaw=0.0))  # behind the robot
    assert teacher.act((0.5, 0.0, 0.0), BLANK) == TURN_LEFT
    assert not teacher.victim_found


def test_a_box_on_the_line_hides_the_victim() -> None:
    teacher = SearchTeacher()
    teacher.reset(arena((-0.5, 0.0), WALL_OF_BOXES, agent_yaw=math.pi))
    teacher.act((0.5, 0.0, math.pi), BLANK)
    assert not teacher.victim_found
    far = SearchTeacher(SearchConfig(sight_range=0.5))
    far.reset(arena((-0.5, 0.0), agent_yaw=math.pi))
    far.act((0.5, 0.0, math.pi), BLANK)
    assert not far.victim_found  # in the field of view and on a clear line, but beyond sight_range


def test_the_frames_detector_finds_the_victim_too() -> None:
    frame = BLANK.copy()
    frame[18:22, 24:28] = (200, 20, 20)  # a red blob
    teacher = SearchTeacher()
    teacher.reset(arena((-0.5, 0.0), WALL_OF_BOXES, agent_yaw=math.pi))
    teacher.act((0.5, 0.0, math.pi), frame)
    assert teacher.victim_found


def test_its_search_does_not_depend_on_where_the_hidden_victim_is() -> None:
    """Until the victim is in sight, two arenas that differ only in where it hides are searched alike."""
    poses = [(0.5, 0.0, 0.3 * k) for k in range(12)] + [(0.5 - 0.05 * k, 0.1 * k, 1.0) for k in range(8)]
    actions = []
    for hidden in ((-0.6, 0.8), (-0.6, -0.8)):
        teacher = SearchTeacher()
        teacher.reset(arena(hidden, WALL_OF_BOXES))
        actions.append([teacher.act(pose, BLANK) for pose in poses if not teacher.victim_found])
        assert not teacher.victim_found
    assert actions[0] == actions[1]
    assert actions[0][:10] == [TURN_LEFT] * 10  # the look around
    assert set(actions[0][10:]) - {TURN_LEFT}  # then it drives


@pytest.mark.parametrize("layout", ["anywhere", "swapped"])
def test_it_finds_the_victim_in_arenas_it_was_not_told_about(layout: str) -> None:
    env = DirectEnv()
    teacher = SearchTeacher()
    steps = []
    try:
        for index in range(3):
            obs, info = env.reset(options={"arena_seed": 1_000_000, "arena_index": index, "layout": layout})
            teacher.reset(generate_arena(ArenaConfig(), 1_000_000, index, layout))
            for step in range(1, 301):
                obs, _, terminated, _, info = env.step(teacher.act(info["pose"], obs))
                if terminated:
                    steps.append(step)
                    break
    finally:
        env.close()
    assert len(steps) == 3, f"reached {len(steps)} of 3 victims within 300 steps"


def test_teachers_give_the_search_teachers_labels() -> None:
    cfg = make_config("paper", teacher="search", teacher_labels=True)
    teachers = Teachers(1, baseline_mode=False, training=True, cfg=cfg)
    layout = generate_arena(ArenaConfig(), 3, 4, "anywhere")
    teachers.begin(0, True, False, (3, 4, "anywhere"), layout.victim_xy)
    label = teachers.planner_label(0, True, (*layout.agent_xy, layout.agent_yaw), BLANK)
    assert label in range(len(ACTIONS))
    assert teachers.planner_label(0, False, (*layout.agent_xy, layout.agent_yaw), BLANK) == -1


def test_the_search_teacher_may_label_and_mix() -> None:
    cfg = make_config("paper", teacher="search", teacher_labels=True, teacher_mix=0.5, teacher_mix_episodes=10)
    assert cfg.teacher == "search"


def test_the_teacher_sweep_runs_an_episode_of_each_teacher() -> None:
    from launch_scripts.experiments.teacher_sweep import run_episode

    env = DirectEnv()
    try:
        for teacher in (PlannerTeacher(), SearchTeacher()):
            success, steps = run_episode(env, teacher, 1_000_000, 0, "anywhere", "", 200)
            assert success and steps < 200
    finally:
        env.close()

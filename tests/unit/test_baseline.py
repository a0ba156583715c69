"""The hand-written baseline (sar_agent.baseline): config checks, its rules on synthetic frames, one episode."""

from __future__ import annotations

import numpy as np
import pytest

from sar_agent.baseline import BaselineConfig, VictimSeeker, blurred, free_range, victim_mask
from sar_agent.task import ACTIONS

FORWARD, FORWARD_LEFT, FORWARD_RIGHT, TURN_LEFT, TURN_RIGHT = (
    [a.name for a in ACTIONS].index(n) for n in ("forward", "forward_left", "forward_right", "turn_left",
                                                   "turn_right"))
H, W = 39, 52
FLOOR, WALL, BOX, SKY = (140, 135, 128), (60, 80, 200), (158, 115, 64), (255, 255, 255)


def scene(victim_column: int | None = None, colour: tuple[int, int, int] = (230, 25, 25)) -> np.ndarray:
    """Open floor up to a wall about 2 m away (its top 2 rows above the horizon, row 19, under the
    white sky; its foot a row below), optionally a 4x3 victim at a column."""
    frame = np.empty((H, W, 3), np.uint8)
    frame[:17], frame[17:20], frame[20:] = SKY, WALL, FLOOR
    if victim_column is not None:
        frame[18:21, victim_column - 2: victim_column + 2] = colour
    return frame


def looking_around(seeker: VictimSeeker) -> None:
    """Let the seeker see open floor first (it learns the floor's colour) and finish its first spin."""
    for _ in range(seeker.config.spin_turns + 1):
        seeker.act(scene())


@pytest.mark.parametrize("changes", [{"red_excess": 0.0}, {"red_excess": 1.2}, {"centred": 0.7},
                                     {"blocked_range": 0.4, "clear_range": 0.3}, {"spin_turns": 0},
                                     {"floor_tolerance": 0.0}, {"victim_memory": -1}])
def test_config_rejects_nonsense(changes: dict) -> None:
    with pytest.raises(ValueError):
        BaselineConfig(**changes)


def test_default_config_is_valid() -> None:
    assert BaselineConfig().spin_turns == 10


@pytest.mark.parametrize("column, expected", [(8, {TURN_LEFT, FORWARD_LEFT}), (44, {TURN_RIGHT, FORWARD_RIGHT}),
                                              (26, {FORWARD})])
def test_steers_towards_the_victim(column: int, expected: set[int]) -> None:
    seeker = VictimSeeker()
    seeker.act(scene())  # the first frame: the floor's colour, and the spin starts
    assert seeker.act(scene(column)) in expected
    assert seeker.last_state == "approach"


@pytest.mark.parametrize("colour", [(242, 102, 25), (115, 13, 13), (103, 11, 11)])  # orange, dark red, dim red
def test_detects_other_reds(colour: tuple[int, int, int]) -> None:
    seeker = VictimSeeker()
    seeker.act(scene())
    assert seeker.act(scene(40, colour)) in {TURN_RIGHT, FORWARD_RIGHT}


def test_brown_box_is_no_victim_but_an_obstacle() -> None:
    seeker = VictimSeeker()
    looking_around(seeker)
    frame = scene()
    frame[5:, 10:42] = BOX  # a box filling the lower centre
    assert seeker.act(frame) in {TURN_LEFT, TURN_RIGHT}
    assert seeker.last_state != "approach"


def test_grey_box_is_an_obstacle_too() -> None:
    seeker = VictimSeeker()
    looking_around(seeker)
    frame = scene()
    frame[5:, 10:42] = (89, 94, 107)
    assert seeker.act(frame) in {TURN_LEFT, TURN_RIGHT}


def test_noise_without_red_searches() -> None:
    rng = np.random.default_rng(0)
    seeker = VictimSeeker()
    actions = []
    for _ in range(5):
        noisy = scene().astype(float) + rng.normal(0.0, 10.0, (H, W, 3))
        actions.append(seeker.act(np.clip(noisy, 0, 255).astype(np.uint8)))
        assert seeker.last_state == "search"
    assert set(actions) <= {TURN_LEFT, TURN_RIGHT}  # the look-around at the start


def test_memory_keeps_the_bearing_for_a_while() -> None:
    seeker = VictimSeeker()
    looking_around(seeker)
    seeker.act(scene(10))
    states = []
    for _ in range(seeker.config.victim_memory + 2):
        seeker.act(scene())
        states.append(seeker.last_state)
    assert states[: seeker.config.victim_memory] == ["approach"] * seeker.config.victim_memory
    assert states[-1] != "approach"


def test_a_still_view_while_driving_escapes() -> None:
    seeker = VictimSeeker()
    looking_around(seeker)
    frozen = scene()
    actions = [seeker.act(frozen) for _ in range(seeker.config.stuck_steps + 2)]
    assert actions[0] == FORWARD  # open floor: drive on
    assert seeker.last_state == "escape"
    assert actions[-1] in {TURN_LEFT, TURN_RIGHT}


def test_deterministic_and_reset_clears_memory() -> None:
    rng = np.random.default_rng(1)
    frames = [np.clip(scene(int(rng.integers(4, 48))).astype(float) + rng.normal(0, 8, (H, W, 3)), 0, 255)
              .astype(np.uint8) if k % 3 else scene() for k in range(30)]
    seeker = VictimSeeker()
    first = [seeker.act(f) for f in frames]
    seeker.reset()
    assert [seeker.act(f) for f in frames] == first
    assert VictimSeeker().act(frames[0]) == first[0]


def test_other_frame_sizes() -> None:
    seeker = VictimSeeker()
    small = np.zeros((12, 16, 3), np.uint8) + np.array(FLOOR, np.uint8)
    small[:5] = SKY
    small[5:7, 12:14] = (230, 25, 25)
    seeker.act(small)
    assert seeker.act(small) in {TURN_RIGHT, FORWARD_RIGHT}


def test_reaches_the_victim_in_one_arena() -> None:
    from sar_agent.envs import DirectEnv

    env = DirectEnv()
    try:
        obs, _ = env.reset(options={"arena_seed": 1_000_000, "arena_index": 2, "max_steps": 400,
                                    "layout": "anywhere", "shift": ""})
        seeker = VictimSeeker()
        for _ in range(120):
            obs, _, terminated, truncated, _ = env.step(seeker.act(obs))
            if terminated or truncated:
                break
        assert terminated
    finally:
        env.close()


def test_a_wall_of_the_floors_colour_is_ranged_by_its_top_edge() -> None:
    """Grey walls look like the floor: the floor-colour run sees no foot, but the sky ends at the
    wall's top (row 8 once the 3x3 blur spreads it), 11 rows above the horizon (row 19):
    (0.1 - 0.028) m x 58.3 px / 11 rows = 0.38 m away."""
    frame = np.empty((H, W, 3), np.uint8)
    frame[:9], frame[9:] = SKY, FLOOR
    image = blurred(frame)
    config = BaselineConfig()
    ranges = free_range(image, np.array(FLOOR, np.float32), victim_mask(image, config), config)
    assert ranges[5:-5] == pytest.approx(0.38, abs=0.01)
    open_floor = blurred(scene())
    far = free_range(open_floor, np.array(FLOOR, np.float32), victim_mask(open_floor, config), config)
    assert far.min() > 1.2  # the wall about 2 m away in scene(), its edges blurred by a row

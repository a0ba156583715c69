"""sar_sim.arena: the paper's layout statistics and (seed, index) determinism. Pure numpy, no ROS."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from sar_msgs_py import epuck
from sar_sim.arena import LAYOUTS, ArenaLayout, Layout, arena_rng, generate_arena
from sar_sim.config import ArenaConfig

CFG = ArenaConfig()
BOX_RADIUS = CFG.obstacle_size * math.sqrt(2.0) / 2.0  # circumscribed circle of a box
ROBOT_RADIUS = epuck.BODY_RADIUS


@pytest.fixture(scope="module")
def layouts() -> list[ArenaLayout]:
    return [generate_arena(CFG, seed, index) for seed in (0, 1, 12345) for index in range(100)]


def _circles(layout: ArenaLayout) -> list[tuple[float, float, float]]:
    return ([(*layout.victim_xy, ROBOT_RADIUS), (*layout.agent_xy, ROBOT_RADIUS)]
            + [(o.x, o.y, BOX_RADIUS) for o in layout.obstacles])


def test_victim_agent_and_yaw_regions(layouts: list[ArenaLayout]) -> None:
    victims = np.array([layout.victim_xy for layout in layouts])
    agents = np.array([layout.agent_xy for layout in layouts])
    yaws = np.array([layout.agent_yaw for layout in layouts])
    assert victims.min() >= -1.0 and victims.max() <= -0.5
    assert agents.min() >= 0.5 and agents.max() <= 1.0
    assert yaws.min() >= -math.pi and yaws.max() < math.pi
    # Uniform, not stuck in a corner: the samples cover most of each region and all four yaw quadrants.
    assert np.ptp(victims, axis=0).min() > 0.35 and np.ptp(agents, axis=0).min() > 0.35
    assert np.abs(victims.mean(axis=0) - (-0.75)).max() < 0.05
    assert np.abs(agents.mean(axis=0) - 0.75).max() < 0.05
    assert len(set(np.floor(yaws / (math.pi / 2)).astype(int))) == 4
    # The paper's far corner start: the victim is always well over a metre away.
    assert min(layout.distance_to_victim() for layout in layouts) > 2 * math.sqrt(2) * 0.5 - 1e-9


def test_twenty_obstacles_of_the_configured_size(layouts: list[ArenaLayout]) -> None:
    for layout in layouts:
        assert len(layout.obstacles) == 20
        assert all(o.size == CFG.obstacle_size for o in layout.obstacles)
        assert all(0.0 <= o.yaw <= math.pi / 2 for o in layout.obstacles)


def test_obstacles_are_roughly_normal_around_the_centre(layouts: list[ArenaLayout]) -> None:
    xy = np.array([(o.x, o.y) for layout in layouts for o in layout.obstacles])
    assert xy.shape == (6000, 2)
    assert np.abs(xy.mean(axis=0)).max() < 0.03  # standard error ~0.006
    std = xy.std(axis=0)
    assert (0.4 < std).all() and (std < 0.55).all(), std  # sigma 0.5, shrunk a little by clipping
    # Normal, not uniform: about 68% within one sigma of the centre per axis (a uniform on the
    # floor would give ~54%); the clipped tails pile up at the limit.
    within = (np.abs(xy) < CFG.obstacle_sigma).mean()
    assert 0.6 < within < 0.76, within


def test_nothing_overlaps(layouts: list[ArenaLayout]) -> None:
    for layout in layouts:
        for (x1, y1, r1), (x2, y2, r2) in itertools.combinations(_circles(layout), 2):
            assert math.hypot(x1 - x2, y1 - y2) > r1 + r2 + CFG.clearance, (layout.seed, layout.index)


def test_everything_is_inside_the_walls(layouts: list[ArenaLayout]) -> None:
    for layout in layouts:
        for x, y, r in _circles(layout):
            limit = CFG.half_size - r - CFG.clearance + 1e-12
            assert abs(x) <= limit and abs(y) <= limit, (layout.seed, layout.index, x, y)


def test_layout_is_a_pure_function_of_seed_and_index() -> None:
    a = generate_arena(CFG, 7, 3)
    generate_arena(CFG, 7, 4)  # anything in between changes nothing
    np.random.seed(99)  # nor does the global numpy state
    assert generate_arena(CFG, 7, 3) == a
    assert generate_arena(CFG, 7, 3) is not a


@pytest.mark.parametrize("other", [(7, 4), (8, 3), (0, 0), (3, 7)])
def test_different_seed_or_index_gives_a_different_layout(other: tuple[int, int]) -> None:
    a, b = generate_arena(CFG, 7, 3), generate_arena(CFG, *other)
    assert a.victim_xy != b.victim_xy and a.agent_xy != b.agent_xy
    assert a.obstacles != b.obstacles
    assert (b.seed, b.index) == other


def test_arena_rng_streams_are_independent_of_call_order() -> None:
    forward = [arena_rng(5, i).random(4) for i in range(6)]
    backward = [arena_rng(5, i).random(4) for i in reversed(range(6))][::-1]
    np.testing.assert_array_equal(np.array(forward), np.array(backward))
    # Interleaved use of two generators does not couple them either.
    g0, g1 = arena_rng(5, 0), arena_rng(5, 1)
    interleaved = np.array([[g0.random(), g1.random()] for _ in range(4)])
    np.testing.assert_array_equal(interleaved[:, 0], arena_rng(5, 0).random(4))
    np.testing.assert_array_equal(interleaved[:, 1], arena_rng(5, 1).random(4))
    # Distinct streams for distinct (seed, index).
    firsts = {arena_rng(s, i).random() for s in range(4) for i in range(25)}
    assert len(firsts) == 100


def test_generate_arena_is_independent_of_generation_order() -> None:
    forward = [generate_arena(CFG, 2, i) for i in range(5)]
    backward = [generate_arena(CFG, 2, i) for i in reversed(range(5))][::-1]
    assert forward == backward


@pytest.mark.parametrize("seed, index", [(-1, 0), (0, -1)])
def test_negative_seed_or_index_is_rejected(seed: int, index: int) -> None:
    with pytest.raises(ValueError, match=">= 0"):
        arena_rng(seed, index)


@pytest.mark.parametrize("count", [0, 5])
def test_num_obstacles_is_honoured(count: int) -> None:
    layout = generate_arena(replace(CFG, num_obstacles=count), 0, 0)
    assert len(layout.obstacles) == count


def test_arena_config_rejects_nonsense() -> None:
    with pytest.raises(ValueError):
        ArenaConfig(num_obstacles=-1)
    with pytest.raises(ValueError):
        ArenaConfig(obstacle_sigma=0.0)


def test_impossible_arena_raises_instead_of_looping() -> None:
    crowded = ArenaConfig(num_obstacles=200, max_tries=50)
    with pytest.raises(RuntimeError, match="could not place"):
        generate_arena(crowded, 0, 0)


# -- layouts: where the victim and the robot go ------------------------------------------------


def test_the_paper_layout_is_the_default_and_draws_as_before() -> None:
    """Naming the paper's layout changes nothing: every arena of every seed is the one it always was
    (tests/unit/test_world.py and the shipped policies' results depend on these draws)."""
    for seed, index in ((0, 0), (1_000_000, 7), (12345, 99)):
        assert generate_arena(CFG, seed, index, "paper") == generate_arena(CFG, seed, index)
        assert generate_arena(CFG, seed, index, "") == generate_arena(CFG, seed, index)
    first = generate_arena(CFG, 0, 0)
    assert first.layout == "paper"
    assert first.victim_xy == (-0.5285312235585603, -0.841831423807251)  # as before layouts were data


def test_swapped_exchanges_the_corners() -> None:
    arenas = [generate_arena(CFG, seed, index, "swapped") for seed in (0, 3) for index in range(100)]
    victims = np.array([a.victim_xy for a in arenas])
    agents = np.array([a.agent_xy for a in arenas])
    assert victims.min() >= 0.5 and victims.max() <= 1.0
    assert agents.min() >= -1.0 and agents.max() <= -0.5
    assert all(a.layout == "swapped" for a in arenas)


def test_anywhere_spreads_victim_and_robot_over_the_floor_at_least_a_metre_apart() -> None:
    arenas = [generate_arena(CFG, seed, index, "anywhere") for seed in (0, 3) for index in range(200)]
    victims = np.array([a.victim_xy for a in arenas])
    agents = np.array([a.agent_xy for a in arenas])
    assert min(a.distance_to_victim() for a in arenas) >= 1.0
    for points in (victims, agents):
        assert np.abs(points).max() <= CFG.half_size - ROBOT_RADIUS - CFG.clearance
        # Every quadrant of the floor holds victims and starts: no corner tells where the victim is.
        quadrants = {(bool(x > 0), bool(y > 0)) for x, y in points}
        assert len(quadrants) == 4
        assert np.abs(points.mean(axis=0)).max() < 0.12
    # Rejection keeps an arena a pure function of (seed, index, layout), whatever was drawn before.
    assert generate_arena(CFG, 3, 17, "anywhere") == arenas[200 + 17]
    for arena in arenas:
        for (x1, y1, r1), (x2, y2, r2) in itertools.combinations(_circles(arena), 2):
            assert math.hypot(x1 - x2, y1 - y2) > r1 + r2 + CFG.clearance


def test_layouts_are_data_and_refuse_nonsense() -> None:
    assert list(LAYOUTS) == ["paper", "swapped", "anywhere"]
    assert all(layout.description for layout in LAYOUTS.values())
    with pytest.raises(TypeError):
        LAYOUTS["mine"] = LAYOUTS["paper"]  # type: ignore[index]
    with pytest.raises(ValueError, match="unknown layout 'middle'; known: paper, swapped, anywhere"):
        generate_arena(CFG, 0, 0, "middle")
    with pytest.raises(ValueError, match="victim_region"):
        Layout("bad", victim_region=(0.5, 0.2), agent_region=(0.0, 1.0))
    with pytest.raises(ValueError, match="min_distance"):
        Layout("bad", victim_region=(-1.0, 1.0), agent_region=(-1.0, 1.0), min_distance=3.0)

"""sar_sim.world: kinematics, camera, determinism and robustness of the PyBullet core (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sar_msgs_py import epuck
from sar_msgs_py.epuck import MAX_WHEEL_SPEED, WheelSpeeds, wheels_to_twist
from sar_sim.arena import ArenaLayout, generate_arena
from sar_sim.config import SimConfig
from sar_sim.world import World

CONFIG = SimConfig()
# No obstacles, robot at the centre facing +x, victim out of the way in a corner.
FREE = ArenaLayout(seed=0, index=0, victim_xy=(-0.9, -0.9), agent_xy=(0.0, 0.0), agent_yaw=0.0, obstacles=())
# A mix of the agent's actions (forward, arcs, turns), enough to hit things in a real arena.
ACTIONS = (WheelSpeeds(6.28, 6.28), WheelSpeeds(3.14, 6.28), WheelSpeeds(6.28, 3.14),
           WheelSpeeds(-1.57, 1.57), WheelSpeeds(1.57, -1.57), WheelSpeeds(6.28, 6.28))
TOLERANCE = 0.05  # relative, against ideal differential-drive kinematics


@pytest.fixture
def world():
    worlds: list[World] = []

    def make(config: SimConfig = CONFIG) -> World:
        worlds.append(World(config))
        return worlds[-1]

    yield make
    for w in worlds:
        w.close()


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _drive(w: World, speeds: WheelSpeeds, seconds: float, substeps: int = 6) -> dict[str, float]:
    """Hold ``speeds`` for ``seconds``: path length, net displacement, unwrapped rotation and the mean
    reported forward speed and yaw rate (the instantaneous ones chatter by about +-10%)."""
    start = w.robot_state()
    x, y, yaw = start.x, start.y, start.yaw
    path = rotation = 0.0
    forward, yaw_rate = [], []
    for _ in range(round(seconds * w.config.physics_hz / substeps)):
        w.advance(speeds, substeps)
        state = w.robot_state()
        path += math.hypot(state.x - x, state.y - y)
        rotation += _wrap(state.yaw - yaw)
        x, y, yaw = state.x, state.y, state.yaw
        forward.append(state.forward_speed)
        yaw_rate.append(state.yaw_rate)
    return {"path": path, "displacement": math.hypot(x - start.x, y - start.y), "rotation": rotation,
            "forward_speed": float(np.mean(forward)), "yaw_rate": float(np.mean(yaw_rate))}


def _run(w: World, actions: list[WheelSpeeds]) -> tuple[list[bytes], list[tuple[float, ...]]]:
    images, states = [], []
    for speeds in actions:
        w.step(speeds)
        images.append(w.render().tobytes())
        s = w.robot_state()
        states.append((s.x, s.y, s.yaw, s.forward_speed, s.lateral_speed, s.yaw_rate))
    return images, states


def _red_mask(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > 90) & (r > 2.5 * np.maximum(g, b))


# --- kinematics --------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [MAX_WHEEL_SPEED, MAX_WHEEL_SPEED / 2], ids=["full", "half"])
def test_driving_forward_matches_v_times_t(world, speed: float) -> None:
    w = world()
    w.reset(FREE)
    seconds = 4.0
    run = _drive(w, WheelSpeeds(speed, speed), seconds)
    v = speed * epuck.WHEEL_RADIUS
    assert run["displacement"] == pytest.approx(v * seconds, rel=TOLERANCE), (run, v * seconds)
    assert run["path"] == pytest.approx(run["displacement"], rel=0.01)  # a straight line
    assert abs(run["rotation"]) < 0.05
    assert run["forward_speed"] == pytest.approx(v, rel=TOLERANCE)
    state = w.robot_state()
    assert state.x > 0 and abs(state.y) < 0.02  # forward is +x (yaw 0), REP 103
    assert abs(state.lateral_speed) < 0.01


@pytest.mark.parametrize("speed", [MAX_WHEEL_SPEED / 2, -MAX_WHEEL_SPEED], ids=["left-half", "right-full"])
def test_turning_on_the_spot_matches_omega_times_t(world, speed: float) -> None:
    w = world()
    w.reset(FREE)
    seconds = 4.0
    speeds = WheelSpeeds(-speed, speed)
    run = _drive(w, speeds, seconds)
    _, omega = wheels_to_twist(speeds)
    assert run["rotation"] == pytest.approx(omega * seconds, rel=TOLERANCE), (run, omega * seconds)
    assert abs(run["rotation"]) > 2 * math.pi  # several turns: the yaw was unwrapped
    assert run["displacement"] < 0.01  # on the spot
    assert run["yaw_rate"] == pytest.approx(omega, rel=TOLERANCE)


@pytest.mark.parametrize("speeds", [WheelSpeeds(3.14, 6.28), WheelSpeeds(6.28, 3.14), WheelSpeeds(4.71, 1.57)],
                         ids=["left-arc", "right-arc", "tight-right-arc"])
def test_arcs_match_v_and_omega_times_t(world, speeds: WheelSpeeds) -> None:
    w = world()
    w.reset(FREE)
    seconds = 4.0
    run = _drive(w, speeds, seconds)
    v, omega = wheels_to_twist(speeds)
    assert run["path"] == pytest.approx(v * seconds, rel=TOLERANCE), (run, v * seconds)
    assert run["rotation"] == pytest.approx(omega * seconds, rel=TOLERANCE), (run, omega * seconds)


def test_wheel_speeds_are_clipped_to_the_motor_limit(world) -> None:
    fast, limited = world(), world()
    fast.reset(FREE)
    limited.reset(FREE)
    fast.step(WheelSpeeds(100.0, 100.0))
    limited.step(WheelSpeeds(MAX_WHEEL_SPEED, MAX_WHEEL_SPEED))
    assert fast.robot_state() == limited.robot_state()


def test_sim_time_counts_control_periods(world) -> None:
    w = world()
    w.reset(FREE)
    assert w.sim_time_ns == 500_000_000  # the settling period after a reset
    w.step(WheelSpeeds(0.0, 0.0))
    assert w.sim_time_ns == 1_000_000_000
    w.advance(WheelSpeeds(0.0, 0.0), 12)
    assert w.sim_time_ns == 1_100_000_000
    w.reset(FREE)  # sim time keeps running across resets
    assert w.sim_time_ns == 1_600_000_000


def test_robot_rests_where_the_layout_puts_it(world) -> None:
    layout = generate_arena(CONFIG.arena, 0, 0)
    w = world()
    w.reset(layout)
    state = w.robot_state()
    assert (state.x, state.y) == pytest.approx(layout.agent_xy, abs=3e-3)
    assert _wrap(state.yaw - layout.agent_yaw) == pytest.approx(0.0, abs=0.02)
    assert w.victim_xy() == pytest.approx(layout.victim_xy, abs=1e-9)
    assert w.distance_to_victim() == pytest.approx(layout.distance_to_victim(), abs=5e-3)
    # At rest up to contact chatter (measured: a few mm/s and ~0.1 rad/s).
    assert abs(state.forward_speed) < 0.02 and abs(state.yaw_rate) < 0.3


def test_using_a_world_before_reset_raises(world) -> None:
    w = world()
    with pytest.raises(RuntimeError, match="reset"):
        w.step(WheelSpeeds(0.0, 0.0))
    with pytest.raises(RuntimeError, match="reset"):
        w.render()


# --- camera ------------------------------------------------------------------------------------
@pytest.mark.parametrize("width, height", [(epuck.CAMERA_WIDTH, epuck.CAMERA_HEIGHT), (64, 48)])
def test_camera_format(world, width: int, height: int) -> None:
    w = world(SimConfig(image_width=width, image_height=height))
    w.reset(generate_arena(CONFIG.arena, 0, 0))
    image = w.render()
    assert image.shape == (height, width, 3) and image.dtype == np.uint8
    assert image.flags["C_CONTIGUOUS"]
    assert len(np.unique(image.reshape(-1, 3), axis=0)) >= 2  # a scene (wall, floor), not a blank frame


def test_victim_is_red_when_faced_at_close_range(world) -> None:
    w = world(SimConfig(image_width=64, image_height=48))
    facing = ArenaLayout(0, 0, victim_xy=(-0.2, 0.0), agent_xy=(0.0, 0.0), agent_yaw=math.pi, obstacles=())
    w.reset(facing)
    red = _red_mask(w.render())
    assert red.mean() > 0.1, red.mean()
    assert red[:, 28:36].mean() > 0.3  # in the middle of the view
    away = ArenaLayout(0, 0, victim_xy=(-0.2, 0.0), agent_xy=(0.0, 0.0), agent_yaw=0.0, obstacles=())
    w.reset(away)
    assert not _red_mask(w.render()).any()


# --- determinism -------------------------------------------------------------------------------
def test_two_worlds_in_one_process_are_identical(world) -> None:
    layout = generate_arena(CONFIG.arena, 0, 3)
    a, b = world(), world()
    a.reset(layout)
    b.reset(layout)
    assert a.render().tobytes() == b.render().tobytes()
    actions = [ACTIONS[(i // 3) % len(ACTIONS)] for i in range(40)]
    images_a, states_a, images_b, states_b = [], [], [], []
    for speeds in actions:  # interleaved: the two clients do not share state
        for w, images, states in ((a, images_a, states_a), (b, images_b, states_b)):
            image, state = _run(w, [speeds])
            images += image
            states += state
    assert images_a == images_b
    assert states_a == states_b
    assert len(set(images_a)) > 10  # the robot really moved


def test_different_arena_gives_a_different_image(world) -> None:
    a, b = world(), world()
    a.reset(generate_arena(CONFIG.arena, 0, 3))
    b.reset(generate_arena(CONFIG.arena, 0, 4))
    assert a.render().tobytes() != b.render().tobytes()


def test_reset_makes_the_future_independent_of_history(world) -> None:
    layout_a, layout_b = generate_arena(CONFIG.arena, 1, 0), generate_arena(CONFIG.arena, 1, 1)
    actions = [ACTIONS[(i // 2) % len(ACTIONS)] for i in range(25)]
    with_history = world()
    with_history.reset(layout_a)
    _run(with_history, actions)
    with_history.reset(layout_b)
    first_after_history = with_history.render().tobytes()
    images_h, states_h = _run(with_history, actions)
    fresh = world()
    fresh.reset(layout_b)
    assert fresh.render().tobytes() == first_after_history
    images_f, states_f = _run(fresh, actions)
    assert images_h == images_f
    assert states_h == states_f


# --- robustness --------------------------------------------------------------------------------
def test_driving_into_a_wall_keeps_the_state_finite(world) -> None:
    w = world()
    near_wall = ArenaLayout(0, 0, victim_xy=(-0.9, -0.9), agent_xy=(0.85, 0.0), agent_yaw=0.0, obstacles=())
    w.reset(near_wall)
    touched = False
    for i in range(60):
        w.step(WheelSpeeds(MAX_WHEEL_SPEED, MAX_WHEEL_SPEED) if i % 10 else WheelSpeeds(6.28, 4.0))
        touched |= w.in_contact()
        s = w.robot_state()
        values = (s.x, s.y, s.yaw, s.forward_speed, s.lateral_speed, s.yaw_rate)
        assert all(math.isfinite(v) for v in values), values
        limit = CONFIG.arena.half_size - epuck.BODY_RADIUS + 0.005
        assert abs(s.x) < limit and abs(s.y) < limit, (s.x, s.y)  # it did not pass through the wall
    assert touched
    image = w.render()
    assert image.shape == (CONFIG.image_height, CONFIG.image_width, 3)

"""sar_sim.randomization and the world under it: per-arena draws, shifts, frame effects, latency (no ROS)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sar_agent.envs import DirectEnv
from sar_msgs_py.epuck import WheelSpeeds
from sar_sim.arena import generate_arena
from sar_sim.config import SimConfig
from sar_sim.randomization import (
    NOMINAL,
    RANDOMIZATIONS,
    SHIFTS,
    VICTIM_RGBA,
    Appearance,
    Lighting,
    RandomizationConfig,
    apply_shift,
    camera_image,
    draw_appearance,
    frame_rng,
    nominal_appearance,
)
from sar_sim.world import World, appearance_for

TRAIN = RANDOMIZATIONS["train"]
SIZE = (52, 39)


@pytest.fixture(scope="module")
def world() -> World:
    w = World(SimConfig())
    yield w
    w.close()


def _frames(world: World, layout_index: int, appearance: Appearance | None, actions: int = 3) -> list[np.ndarray]:
    world.reset(generate_arena(world.config.arena, 1_000_000, layout_index), appearance)
    frames = [world.render()]
    for _ in range(actions):
        world.step(WheelSpeeds(3.14, 6.28))
        frames.append(world.render())
    return frames


# --- draws ---------------------------------------------------------------------------------------
def test_off_is_nominal_and_makes_no_draws() -> None:
    assert RandomizationConfig().is_off and RANDOMIZATIONS["off"].is_off
    assert draw_appearance(RandomizationConfig(), 3, 4, SIZE) is NOMINAL
    grey = nominal_appearance(distinct_wall_colours=False)
    assert draw_appearance(RandomizationConfig(), 3, 4, SIZE, grey) is grey


def test_an_arena_draws_the_same_appearance_every_time_and_its_own() -> None:
    first = draw_appearance(TRAIN, 7, 11, SIZE)
    assert draw_appearance(TRAIN, 7, 11, SIZE) == first
    others = {draw_appearance(TRAIN, 7, k, SIZE) for k in range(12)} | {draw_appearance(TRAIN, 8, 11, SIZE)}
    assert len(others) == 13 and first != NOMINAL


def test_draws_stay_in_the_training_ranges() -> None:
    nominal = Lighting()
    for k in range(200):
        a = draw_appearance(TRAIN, 0, k, SIZE)
        assert 0.7 * nominal.ambient <= a.lighting.ambient <= 1.3 * nominal.ambient
        assert 0.7 * nominal.diffuse <= a.lighting.diffuse <= 1.3 * nominal.diffuse
        assert 0.0 <= a.pixel_noise <= 4.0 and 0.0 <= a.blur_sigma <= 0.6 and 0.0 <= a.latency <= 0.15
        assert a.render_size in (None, (104, 78))
        for drawn, base in zip(a.wall_rgbas, NOMINAL.wall_rgbas):
            assert all(abs(x - y) <= 0.12 + 1e-12 for x, y in zip(drawn[:3], base[:3]))
        azimuth = math.atan2(a.lighting.direction[1], a.lighting.direction[0])
        off = math.remainder(azimuth - math.atan2(nominal.direction[1], nominal.direction[0]), math.tau)
        assert abs(off) <= math.radians(40.0) + 1e-9


def test_every_shift_lies_outside_the_training_ranges() -> None:
    nominal = Lighting()
    dim, side = apply_shift(NOMINAL, "dim_light").lighting, apply_shift(NOMINAL, "side_light").lighting
    assert dim.ambient < 0.7 * nominal.ambient and dim.diffuse < 0.7 * nominal.diffuse
    assert side.diffuse > 1.3 * nominal.diffuse
    assert apply_shift(NOMINAL, "pixel_noise").pixel_noise > TRAIN.pixel_noise[1]
    assert apply_shift(NOMINAL, "latency").latency > TRAIN.latency[1]
    assert apply_shift(NOMINAL, "hires").render_size == (640, 480)  # training renders at 1x or 2x
    grey = apply_shift(NOMINAL, "grey_walls").wall_rgbas
    assert all(max(abs(x - y) for x, y in zip(g[:3], w[:3])) > 0.12 for g, w in zip(grey, NOMINAL.wall_rgbas))


WIDE = RANDOMIZATIONS["train_wide"]


def _chroma(rgba: tuple[float, ...]) -> float:
    return max(rgba[:3]) - min(rgba[:3])


def test_desaturation_blends_a_wall_towards_its_own_grey() -> None:
    blue = NOMINAL.wall_rgbas[0]
    assert draw_appearance(replace(RandomizationConfig(), wall_desaturation=(0.0, 0.0), wheel_noise=0.01),
                           0, 0, SIZE).wall_rgbas == NOMINAL.wall_rgbas
    grey = draw_appearance(RandomizationConfig(wall_desaturation=(1.0, 1.0)), 0, 0, SIZE).wall_rgbas[0]
    luma = 0.299 * blue[0] + 0.587 * blue[1] + 0.114 * blue[2]
    assert grey[:3] == pytest.approx((luma,) * 3) and grey[3] == blue[3]


def test_train_wide_draws_stay_in_its_ranges_short_of_every_shift() -> None:
    nominal = Lighting()
    faded = 0
    for k in range(200):
        a = draw_appearance(WIDE, 0, k, SIZE)
        assert 0.55 * nominal.ambient <= a.lighting.ambient <= 1.4 * nominal.ambient
        assert 0.0 <= a.pixel_noise <= 6.0 and 0.0 <= a.latency <= 0.3
        faded += any(_chroma(w) < 0.5 * _chroma(n) for w, n in zip(a.wall_rgbas, NOMINAL.wall_rgbas))
        grey = apply_shift(a, "grey_walls").wall_rgbas
        # One grey for all four walls is never drawn: the darkest wall stays far from it.
        assert max(abs(x - y) for g, w in zip(grey, a.wall_rgbas) for x, y in zip(g[:3], w[:3])) > 0.2
    assert faded > 50  # the hue cue fades in a good share of the arenas
    dim = apply_shift(NOMINAL, "dim_light").lighting
    assert dim.ambient < 0.55 * nominal.ambient and dim.diffuse < 0.55 * nominal.diffuse
    assert apply_shift(NOMINAL, "side_light").lighting.diffuse > 1.4 * nominal.diffuse
    assert apply_shift(NOMINAL, "pixel_noise").pixel_noise > WIDE.pixel_noise[1]
    assert apply_shift(NOMINAL, "latency").latency > WIDE.latency[1]


def test_train_shuffle_deals_the_wall_colours_at_random_in_about_half_the_arenas() -> None:
    nominal = np.array([w[:3] for w in NOMINAL.wall_rgbas])

    def dealt(a: Appearance) -> tuple[int, ...]:  # which nominal colour each wall shows (jitter 0.12 keeps them apart)
        return tuple(int(np.argmin(((nominal - np.array(w[:3])) ** 2).sum(axis=1))) for w in a.wall_rgbas)

    shuffle = RANDOMIZATIONS["train_shuffle"]
    deals = [dealt(draw_appearance(shuffle, 0, k, SIZE)) for k in range(400)]
    assert all(sorted(d) == [0, 1, 2, 3] for d in deals)  # the same four colours, on other walls
    assert 0.4 < sum(d != (0, 1, 2, 3) for d in deals) / 400 < 0.53  # half, less the identity deals (1 in 24)
    assert len(set(deals)) == 24
    assert all(dealt(draw_appearance(TRAIN, 0, k, SIZE)) == (0, 1, 2, 3) for k in range(100))
    # Apart from the walls' order, an arena looks as it would under `train`.
    for k in range(20):
        a, b = draw_appearance(shuffle, 0, k, SIZE), draw_appearance(TRAIN, 0, k, SIZE)
        assert sorted(a.wall_rgbas) == sorted(b.wall_rgbas) and replace(a, wall_rgbas=b.wall_rgbas) == b


def test_a_shift_overrides_only_its_own_fields() -> None:
    drawn = draw_appearance(TRAIN, 1, 2, SIZE)
    shifted = apply_shift(drawn, "pixel_noise")
    assert shifted.pixel_noise == 10.0 and replace(shifted, pixel_noise=drawn.pixel_noise) == drawn
    assert apply_shift(drawn, "") is drawn
    with pytest.raises(ValueError, match="unknown shift 'fog'"):
        apply_shift(drawn, "fog")


@pytest.mark.parametrize("fields, message", [
    ({"ambient_scale": (1.2, 0.8)}, "ambient_scale"), ({"pixel_noise": (0.0, math.nan)}, "pixel_noise"),
    ({"render_scales": ()}, "render_scales"), ({"render_scales": (0,)}, "render_scales"),
    ({"wheel_noise": -0.1}, "wheel_noise"), ({"colour_jitter": 2.0}, "colour_jitter"),
    ({"wall_desaturation": (0.0, 1.5)}, "wall_desaturation"), ({"wall_shuffle": 1.5}, "wall_shuffle"),
])
def test_nonsense_ranges_are_refused(fields: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RandomizationConfig(**fields)


# --- the world under an appearance ----------------------------------------------------------------
def test_the_nominal_appearance_renders_exactly_as_before(world: World) -> None:
    plain = _frames(world, 0, None)
    explicit = _frames(world, 0, NOMINAL)
    for a, b in zip(plain, explicit):
        np.testing.assert_array_equal(a, b)


def test_a_randomized_arena_is_reproduced_frame_for_frame(world: World) -> None:
    appearance = draw_appearance(replace(TRAIN, render_scales=(2,)), 1_000_000, 3, SIZE)
    first, second = _frames(world, 3, appearance), _frames(world, 3, appearance)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    nominal = _frames(world, 3, None)
    assert all(np.abs(a.astype(int) - b).mean() > 1.0 for a, b in zip(first, nominal))


def test_two_worlds_in_one_process_draw_the_same_randomized_frames() -> None:
    appearance = draw_appearance(TRAIN, 1_000_000, 5, SIZE)
    worlds = [World(SimConfig()), World(SimConfig())]
    try:
        runs = [_frames(w, 5, appearance) for w in worlds]
    finally:
        for w in worlds:
            w.close()
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_frame_effects_follow_the_arenas_frame_stream() -> None:
    rendered = np.full((39, 52, 3), 100, np.uint8)
    noisy = replace(NOMINAL, pixel_noise=10.0, brightness_jitter=5.0, contrast_jitter=0.1)
    a = camera_image(rendered, noisy, SIZE, frame_rng(4, 2))
    b = camera_image(rendered, noisy, SIZE, frame_rng(4, 2))
    np.testing.assert_array_equal(a, b)
    assert 6.0 < a.astype(float).std() < 14.0  # sigma 10 of noise, clipped only far from 100
    np.testing.assert_array_equal(camera_image(rendered, NOMINAL, SIZE, frame_rng(4, 2)), rendered)


def test_blur_keeps_a_uniform_image_and_softens_an_edge() -> None:
    edge = np.zeros((39, 52, 3), np.uint8)
    edge[:, 26:] = 200
    blurred = camera_image(edge, replace(NOMINAL, blur_sigma=1.0), SIZE, frame_rng(0, 0))
    assert 0 < blurred[0, 25, 0] < 100 < blurred[0, 26, 0] < 200
    assert (blurred[:, :20] == 0).all() and (blurred[:, 32:] == 200).all()


def test_a_render_size_is_area_resized_to_the_camera(world: World) -> None:
    frames = _frames(world, 1, replace(NOMINAL, render_size=(640, 480)), actions=0)
    assert frames[0].shape == (39, 52, 3)
    native = _frames(world, 1, None, actions=0)[0]
    # The same view, only anti-aliased: close on average, different at edges.
    difference = np.abs(frames[0].astype(int) - native)
    assert difference.mean() < 8.0 and difference.max() > 20


def test_latency_delays_the_command_by_its_time(world: World) -> None:
    def travel(latency: float) -> float:
        layout = generate_arena(replace(world.config.arena, num_obstacles=0), 0, 0)
        world.reset(layout, replace(NOMINAL, latency=latency))
        start = world.robot_state()
        world.step(WheelSpeeds(6.28, 6.28))
        end = world.robot_state()
        return math.dist((start.x, start.y), (end.x, end.y))

    full = travel(0.0)
    assert full > 0.05
    assert travel(0.25) == pytest.approx(full / 2, rel=0.15)  # half the period at the old command (stopped)
    assert travel(0.5) < 0.002  # one whole period late: still stopped


def test_wheel_noise_changes_the_path_reproducibly(world: World) -> None:
    def pose(noise: float) -> tuple[float, float]:
        layout = generate_arena(replace(world.config.arena, num_obstacles=0), 0, 0)
        world.reset(layout, replace(NOMINAL, wheel_noise=noise))
        for _ in range(4):
            world.step(WheelSpeeds(6.28, 6.28))
        state = world.robot_state()
        return state.x, state.y

    assert pose(0.05) == pose(0.05) != pose(0.0)


# --- the env seam -------------------------------------------------------------------------------
def test_direct_env_takes_randomization_and_shift_from_the_reset_options() -> None:
    env = DirectEnv()
    try:
        options = {"arena_seed": 1_000_000, "arena_index": 2}
        nominal, _ = env.reset(options=options)
        dr, _ = env.reset(options={**options, "randomization": "train"})
        dr_again, _ = env.reset(options={**options, "randomization": "train"})
        grey, _ = env.reset(options={**options, "shift": "grey_walls"})
        np.testing.assert_array_equal(dr, dr_again)
        assert not np.array_equal(dr, nominal) and not np.array_equal(grey, nominal)
        assert env._world.appearance == appearance_for(env.sim_config, 1_000_000, 2, shift="grey_walls")
        with pytest.raises(ValueError, match="unknown randomization 'heavy'"):
            env.reset(options={**options, "randomization": "heavy"})
    finally:
        env.close()


def test_the_shift_suite_holds_nine_described_conditions() -> None:
    assert list(SHIFTS) == ["grey_walls", "dim_light", "side_light", "pixel_noise", "latency", "orange_victim",
                            "dark_victim", "grey_boxes", "hires"]
    assert all(shift.description for shift in SHIFTS.values())


def test_the_victim_and_box_shifts_recolour_only_their_surface() -> None:
    """orange_victim and dark_victim change the victim alone, grey_boxes the boxes alone."""
    for name, changed in (("orange_victim", "victim_rgba"), ("dark_victim", "victim_rgba"),
                          ("grey_boxes", "obstacle_rgba")):
        shifted = apply_shift(NOMINAL, name)
        assert getattr(shifted, changed) != getattr(NOMINAL, changed)
        assert replace(shifted, **{changed: getattr(NOMINAL, changed)}) == NOMINAL, name
    victim_red = np.asarray(VICTIM_RGBA[:3])
    for name in ("orange_victim", "dark_victim"):
        victim = np.asarray(apply_shift(NOMINAL, name).victim_rgba[:3])
        assert np.abs(victim - victim_red).max() >= 0.3  # not TinyRenderer's red any more
        assert victim[0] > 2 * victim[1:].max() or victim[0] > victim[1] > victim[2]  # still a red-orange hue

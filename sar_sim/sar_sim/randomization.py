"""Domain randomization and named shifts of the simulated camera and drive (pure numpy, no physics).

An arena's ``Appearance`` (light, surface colours, camera effects, actuation) is drawn from the
arena's own seed stream, ``SeedSequence(seed, spawn_key=(index, APPEARANCE_STREAM))``, beside the
layout's ``(index,)``: randomization never moves a box, and an arena is still a pure function of
(seed, index), in-process or through ROS. The per-frame draws (pixel noise, brightness, contrast)
and per-command draws (wheel noise) come from two more streams of the same arena, in the order the
world renders and steps, so runs stay bit-identical across processes.

Everything is off by default (``RandomizationConfig()``), and the nominal appearance renders
exactly as a world without randomization. ``RANDOMIZATIONS`` holds the named training ranges
(what ``strong_dr`` trains with); ``SHIFTS`` the evaluation suite: fixed conditions outside those
ranges, applied to the same held-out arenas.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from sar_msgs_py.images import fit

APPEARANCE_STREAM, FRAME_STREAM, MOTION_STREAM = 1, 2, 3

RGBA = tuple[float, float, float, float]
FLOOR_RGBA: RGBA = (0.55, 0.53, 0.50, 1.0)
OBSTACLE_RGBA: RGBA = (0.62, 0.45, 0.25, 1.0)
VICTIM_RGBA: RGBA = (0.9, 0.1, 0.1, 1.0)
GREY_WALL_RGBA: RGBA = (0.7, 0.7, 0.7, 1.0)
# +x, -x, +y, -y walls. Distinct colours give the camera-only agent a heading cue.
WALL_RGBAS: tuple[RGBA, RGBA, RGBA, RGBA] = ((0.2, 0.3, 0.85, 1.0), (0.9, 0.8, 0.15, 1.0),
                                             (0.2, 0.7, 0.3, 1.0), (0.6, 0.3, 0.7, 1.0))


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer's light, at its own defaults for a z-up world (what a plain getCameraImage uses)."""

    direction: tuple[float, float, float] = (-50.0, 30.0, 100.0)  # towards the light, world frame
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05

    def renderer_arguments(self) -> dict[str, object]:
        return {"lightDirection": list(self.direction), "lightColor": [1.0, 1.0, 1.0], "lightDistance": 2.0,
                "lightAmbientCoeff": self.ambient, "lightDiffuseCoeff": self.diffuse,
                "lightSpecularCoeff": self.specular}


@dataclass(frozen=True)
class Appearance:
    """How one arena looks and drives: drawn once per arena, or nominal."""

    lighting: Lighting = field(default_factory=Lighting)
    floor_rgba: RGBA = FLOOR_RGBA
    wall_rgbas: tuple[RGBA, RGBA, RGBA, RGBA] = WALL_RGBAS
    obstacle_rgba: RGBA = OBSTACLE_RGBA
    victim_rgba: RGBA = VICTIM_RGBA
    render_size: tuple[int, int] | None = None  # (width, height) rendered, then area-resized; None = the camera's
    blur_sigma: float = 0.0  # px of the published image, Gaussian
    brightness_jitter: float = 0.0  # grey levels: each frame is offset by U(-x, x)
    contrast_jitter: float = 0.0  # each frame is scaled about mid-grey by U(1 - x, 1 + x)
    pixel_noise: float = 0.0  # grey levels, std of per-pixel Gaussian noise on each frame
    latency: float = 0.0  # s of sim time before a command reaches the wheels
    wheel_noise: float = 0.0  # relative std of each wheel's speed, drawn per command

    @property
    def has_frame_effects(self) -> bool:
        return any((self.blur_sigma, self.brightness_jitter, self.contrast_jitter, self.pixel_noise))


NOMINAL = Appearance()


def _range(name: str, bounds: tuple[float, float], low: float, high: float) -> list[str]:
    lo, hi = bounds
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi <= high):
        return [f"{name} must be a range (low, high) within [{low}, {high}], got {bounds!r}"]
    return []


@dataclass(frozen=True)
class RandomizationConfig:
    """The ranges each arena's appearance is drawn from; every default leaves the world nominal."""

    light_direction_jitter: float = 0.0  # rad: azimuth within +-x and elevation within +-x/2 of nominal
    ambient_scale: tuple[float, float] = (1.0, 1.0)  # times the nominal ambient coefficient
    diffuse_scale: tuple[float, float] = (1.0, 1.0)  # times the nominal diffuse coefficient
    colour_jitter: float = 0.0  # each surface's (floor, each wall, boxes, victim) RGB moves by U(-x, x)
    render_scales: tuple[int, ...] = (1,)  # render at k x the camera size and area-resize, k drawn per arena
    blur_sigma: tuple[float, float] = (0.0, 0.0)  # px
    brightness_jitter: float = 0.0  # grey levels, per frame
    contrast_jitter: float = 0.0  # relative, per frame
    pixel_noise: tuple[float, float] = (0.0, 0.0)  # grey levels of noise std, drawn per arena
    latency: tuple[float, float] = (0.0, 0.0)  # s
    wheel_noise: float = 0.0  # relative std per command
    wall_desaturation: tuple[float, float] = (0.0, 0.0)  # each wall's RGB blended towards its grey by U(low, high)
    wall_shuffle: float = 0.0  # probability per arena that the four wall colours are dealt to the walls at random

    def __post_init__(self) -> None:
        problems = [
            *_range("ambient_scale", self.ambient_scale, 0.0, 3.0),
            *_range("diffuse_scale", self.diffuse_scale, 0.0, 3.0),
            *_range("blur_sigma", self.blur_sigma, 0.0, 5.0),
            *_range("pixel_noise", self.pixel_noise, 0.0, 64.0),
            *_range("latency", self.latency, 0.0, 5.0),
            *_range("wall_desaturation", self.wall_desaturation, 0.0, 1.0),
        ]
        for name, value, high in (("light_direction_jitter", self.light_direction_jitter, math.pi),
                                  ("colour_jitter", self.colour_jitter, 1.0),
                                  ("brightness_jitter", self.brightness_jitter, 128.0),
                                  ("contrast_jitter", self.contrast_jitter, 1.0),
                                  ("wheel_noise", self.wheel_noise, 0.5),
                                  ("wall_shuffle", self.wall_shuffle, 1.0)):
            if not (math.isfinite(value) and 0.0 <= value <= high):
                problems.append(f"{name} must be in [0, {high}], got {value!r}")
        if not self.render_scales or any(not isinstance(k, int) or not 1 <= k <= 16 for k in self.render_scales):
            problems.append(f"render_scales must be integers in [1, 16], got {self.render_scales!r}")
        if problems:
            raise ValueError("invalid RandomizationConfig: " + "; ".join(problems))

    @property
    def is_off(self) -> bool:
        return self == RandomizationConfig()


# A camera that is not TinyRenderer's flat colours: light from +-40 deg around the nominal
# direction at 0.7-1.3 of its strength, surfaces +-0.12 off their colour (walls keep their hue
# cue), blur up to 0.6 px, per-frame exposure changes and sensor noise up to 4 grey levels,
# half the arenas rendered at twice the size and area-resized (a real sensor integrates over
# each pixel), command latency up to 0.15 s and 5 % wheel-speed noise. The shift suite below
# lies outside every one of these ranges.
_TRAIN = RandomizationConfig(
    light_direction_jitter=math.radians(40.0), ambient_scale=(0.7, 1.3), diffuse_scale=(0.7, 1.3),
    colour_jitter=0.12, render_scales=(1, 2), blur_sigma=(0.0, 0.6), brightness_jitter=12.0,
    contrast_jitter=0.12, pixel_noise=(0.0, 4.0), latency=(0.0, 0.15), wheel_noise=0.05)

# Named training ranges (`-p randomization:=train` on sim_node, or DQNConfig.randomization).
RANDOMIZATIONS: Mapping[str, RandomizationConfig] = MappingProxyType({
    "off": RandomizationConfig(),
    "train": _TRAIN,
    # `train` widened towards the shift suite, each range still short of its shift: light at
    # 0.55-1.4 (dim_light: 0.45), noise up to 6 (pixel_noise: 10), latency up to 0.3 s (latency:
    # 0.5 s), and each wall up to 0.8 of the way to its own grey, so the hue cue fades in some
    # arenas and the victim itself has to be found (grey_walls: all walls one grey, hue and
    # brightness cue both gone).
    "train_wide": replace(_TRAIN, ambient_scale=(0.55, 1.4), diffuse_scale=(0.55, 1.4), colour_jitter=0.15,
                          pixel_noise=(0.0, 6.0), latency=(0.0, 0.3), wall_desaturation=(0.0, 0.8)),
    # `train`, with the four wall colours dealt to the walls at random in half the arenas: there a
    # wall's colour tells nothing of the heading, and the victim itself has to be found (the
    # grey_walls shift takes the colours away altogether: outside this range too).
    "train_shuffle": replace(_TRAIN, wall_shuffle=0.5),
})


@dataclass(frozen=True)
class Shift:
    """A fixed evaluation condition: the appearance fields it sets, whatever the arena drew."""

    description: str
    fields: Mapping[str, object]


_DIM = Lighting(ambient=0.6 * 0.45, diffuse=0.35 * 0.45)
_SIDE = Lighting(direction=(0.3, -1.0, 0.25), ambient=0.45, diffuse=0.9)  # low, from the -y side, 2.6x diffuse
SHIFTS: Mapping[str, Shift] = MappingProxyType({
    "grey_walls": Shift("all four walls grey: no colour tells the heading", {"wall_rgbas": (GREY_WALL_RGBA,) * 4}),
    "dim_light": Shift("ambient and diffuse light at 0.45 of nominal (training: 0.7-1.3)", {"lighting": _DIM}),
    "side_light": Shift("strong low light from the -y side, 2.6x the diffuse strength (training: 1.3x, +-40 deg)",
                        {"lighting": _SIDE}),
    "pixel_noise": Shift("Gaussian pixel noise of std 10 grey levels (training: up to 4)", {"pixel_noise": 10.0}),
    "latency": Shift("commands reach the wheels 0.5 s late, one default control period (training: up to 0.15 s)",
                     {"latency": 0.5}),
    # Not TinyRenderer's saturated red: a victim in an orange-red (a rescuer's jacket) and in a
    # dark red, and rubble of another colour than the training's brown boxes.
    "orange_victim": Shift("the victim orange-red (0.95, 0.4, 0.1) instead of red (0.9, 0.1, 0.1)",
                           {"victim_rgba": (0.95, 0.4, 0.1, 1.0)}),
    "dark_victim": Shift("the victim dark red (0.45, 0.05, 0.05), half the brightness of the training's",
                         {"victim_rgba": (0.45, 0.05, 0.05, 1.0)}),
    "grey_boxes": Shift("the boxes dark blue-grey (0.35, 0.37, 0.42) instead of brown (0.62, 0.45, 0.25)",
                        {"obstacle_rgba": (0.35, 0.37, 0.42, 1.0)}),
    "hires": Shift("rendered at 640x480, the real e-puck2's camera, and area-resized (training: 1x or 2x)",
                   {"render_size": (640, 480)}),
})


def _stream(seed: int, index: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(index, stream)))


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """Per-frame draws of arena (seed, index), in render order."""
    return _stream(seed, index, FRAME_STREAM)


def motion_rng(seed: int, index: int) -> np.random.Generator:
    """Per-command draws of arena (seed, index), in command order."""
    return _stream(seed, index, MOTION_STREAM)


def _jitter(rgba: RGBA, amount: float, rng: np.random.Generator) -> RGBA:
    rgb = np.clip(np.asarray(rgba[:3]) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), rgba[3])


def _desaturated(rgba: RGBA, amount: float) -> RGBA:
    """``rgba`` blended by ``amount`` towards the grey of its own luma (Rec. 601 weights)."""
    rgb = np.asarray(rgba[:3])
    grey = float(rgb @ (0.299, 0.587, 0.114))
    out = rgb + amount * (grey - rgb)
    return (float(out[0]), float(out[1]), float(out[2]), rgba[3])


def _rotated_light(direction: tuple[float, float, float], azimuth: float, elevation: float
                   ) -> tuple[float, float, float]:
    x, y, z = direction
    horizontal = math.hypot(x, y)
    phi = math.atan2(y, x) + azimuth
    theta = min(max(math.atan2(z, horizontal) + elevation, math.radians(10.0)), math.radians(85.0))
    return (math.cos(theta) * math.cos(phi), math.cos(theta) * math.sin(phi), math.sin(theta))


def nominal_appearance(distinct_wall_colours: bool = True) -> Appearance:
    """The world without randomization (all grey walls when ``distinct_wall_colours`` is false)."""
    return NOMINAL if distinct_wall_colours else replace(NOMINAL, wall_rgbas=(GREY_WALL_RGBA,) * 4)


def draw_appearance(config: RandomizationConfig, seed: int, index: int, camera_size: tuple[int, int],
                    nominal: Appearance = NOMINAL) -> Appearance:
    """Arena (seed, index)'s appearance under ``config``, about ``nominal``; ``nominal`` itself when
    ``config`` is off."""
    if config.is_off:
        return nominal
    rng = _stream(seed, index, APPEARANCE_STREAM)
    # Every draw is made, in this order, whatever the ranges: one range never shifts another's draws.
    jitter = config.light_direction_jitter
    azimuth, elevation = rng.uniform(-jitter, jitter), rng.uniform(-jitter / 2, jitter / 2)
    ambient, diffuse = rng.uniform(*config.ambient_scale), rng.uniform(*config.diffuse_scale)
    light = nominal.lighting
    lighting = replace(light, direction=_rotated_light(light.direction, azimuth, elevation),
                       ambient=light.ambient * ambient, diffuse=light.diffuse * diffuse)
    amount = config.colour_jitter
    floor, obstacle, victim = (_jitter(c, amount, rng)
                               for c in (nominal.floor_rgba, nominal.obstacle_rgba, nominal.victim_rgba))
    walls = tuple(_jitter(c, amount, rng) for c in nominal.wall_rgbas)
    scale = int(rng.choice(config.render_scales))
    blur, noise, latency = (float(rng.uniform(*bounds))
                            for bounds in (config.blur_sigma, config.pixel_noise, config.latency))
    # Drawn last, so that adding them left every earlier profile's arenas as they were.
    walls = tuple(_desaturated(c, float(rng.uniform(*config.wall_desaturation))) for c in walls)
    shuffled, order = rng.uniform() < config.wall_shuffle, rng.permutation(len(walls))
    if shuffled:
        walls = tuple(walls[k] for k in order)
    width, height = camera_size
    return Appearance(
        lighting=lighting, floor_rgba=floor, wall_rgbas=walls, obstacle_rgba=obstacle, victim_rgba=victim,
        render_size=None if scale == 1 else (scale * width, scale * height),
        blur_sigma=blur, brightness_jitter=config.brightness_jitter, contrast_jitter=config.contrast_jitter,
        pixel_noise=noise, latency=latency, wheel_noise=config.wheel_noise)


def randomization_named(name: str) -> RandomizationConfig:
    if name not in RANDOMIZATIONS:
        raise ValueError(f"unknown randomization '{name}'; known: {', '.join(RANDOMIZATIONS)}")
    return RANDOMIZATIONS[name]


def apply_shift(appearance: Appearance, name: str) -> Appearance:
    """``appearance`` under shift ``name`` ('' = none)."""
    if not name:
        return appearance
    if name not in SHIFTS:
        raise ValueError(f"unknown shift '{name}'; known: {', '.join(SHIFTS)}")
    return replace(appearance, **SHIFTS[name].fields)


def _gaussian_kernel(sigma: float) -> np.ndarray:
    radius = max(1, math.ceil(3.0 * sigma))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    return kernel / kernel.sum()


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur with edge padding (float64 in, float64 out)."""
    kernel = _gaussian_kernel(sigma)
    radius = len(kernel) // 2
    out = image
    for axis in (0, 1):
        pad = [(0, 0)] * 3
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, mode="edge")
        length = out.shape[axis]
        out = sum(w * np.take(padded, np.arange(k, k + length), axis=axis) for k, w in enumerate(kernel))
    return out


def camera_image(rendered: np.ndarray, appearance: Appearance, size: tuple[int, int],
                 rng: np.random.Generator) -> np.ndarray:
    """The published frame: the render area-resized to ``size`` (width, height), then the frame
    effects in the order a camera applies them (optics blur, exposure, sensor noise)."""
    width, height = size
    image = fit(rendered, height, width)
    if not appearance.has_frame_effects:
        return image
    # Every frame takes the same draws whatever is enabled, so one effect never shifts another's.
    offset = rng.uniform(-1.0, 1.0) * appearance.brightness_jitter
    gain = 1.0 + rng.uniform(-1.0, 1.0) * appearance.contrast_jitter
    noise = rng.standard_normal(image.shape)
    pixels = image.astype(np.float64)
    if appearance.blur_sigma > 0:
        pixels = _blur(pixels, appearance.blur_sigma)
    pixels = (pixels - 127.5) * gain + 127.5 + offset + appearance.pixel_noise * noise
    return np.clip(np.rint(pixels), 0, 255).astype(np.uint8)

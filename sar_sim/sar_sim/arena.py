"""Arena layouts: where the victim, the agent and the boxes go. Pure numpy, no physics.

An arena is a pure function of (seed, index, layout): the same triple always gives the same arena,
whatever else has happened, which is what makes a resumed training run follow the same trajectory.
``LAYOUTS`` names the rules for the victim's and the robot's places, as ``SHIFTS`` names the
appearance conditions: ``paper`` (the victim in the -x,-y corner, the robot in the +x,+y one),
``swapped`` (the two corners exchanged) and ``anywhere`` (both uniform over the floor, at least
1 m apart), where no corner tells the robot where the victim is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from sar_msgs_py import epuck
from sar_sim.config import ArenaConfig

PAPER_LAYOUT = "paper"


@dataclass(frozen=True)
class Obstacle:
    x: float
    y: float
    yaw: float
    size: float


@dataclass(frozen=True)
class ArenaLayout:
    seed: int
    index: int
    victim_xy: tuple[float, float]
    agent_xy: tuple[float, float]
    agent_yaw: float
    obstacles: tuple[Obstacle, ...]
    layout: str = PAPER_LAYOUT  # the name of the rule that placed the victim and the robot

    def distance_to_victim(self) -> float:
        return math.dist(self.agent_xy, self.victim_xy)


@dataclass(frozen=True)
class Layout:
    """Where an arena's victim and robot go: each uniform on x and y over its region, given as a
    fraction of ``ArenaConfig.half_size`` (-1 and 1 are the walls), the robot at least
    ``min_distance`` m from the victim (redrawn until it is, from the arena's own stream)."""

    description: str
    victim_region: tuple[float, float]
    agent_region: tuple[float, float]
    min_distance: float = 0.0  # m, centre to centre

    def __post_init__(self) -> None:
        for name, (low, high) in (("victim_region", self.victim_region), ("agent_region", self.agent_region)):
            if not -1.0 <= low < high <= 1.0:
                raise ValueError(f"{name} must be (low, high) within [-1, 1], got {(low, high)!r}")
        if not 0.0 <= self.min_distance < 2.0 * math.sqrt(2.0):
            raise ValueError(f"min_distance must be in [0, 2.83) m, got {self.min_distance!r}")


LAYOUTS: Mapping[str, Layout] = MappingProxyType({
    PAPER_LAYOUT: Layout("victim in the -x,-y corner, robot in the +x,+y corner (the paper)",
                         victim_region=(-1.0, -0.5), agent_region=(0.5, 1.0)),
    "swapped": Layout("the paper's corners exchanged: victim in the +x,+y corner, robot in the -x,-y one",
                      victim_region=(0.5, 1.0), agent_region=(-1.0, -0.5)),
    "anywhere": Layout("victim and robot uniform over the floor, at least 1 m apart: no corner cue",
                       victim_region=(-1.0, 1.0), agent_region=(-1.0, 1.0), min_distance=1.0),
})


def layout_named(name: str) -> Layout:
    """A layout by name ('' = the paper's)."""
    name = name or PAPER_LAYOUT
    if name not in LAYOUTS:
        raise ValueError(f"unknown layout '{name}'; known: {', '.join(LAYOUTS)}")
    return LAYOUTS[name]


def arena_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of arena ``index`` in the sequence of ``seed`` (independent streams)."""
    if seed < 0 or index < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed}, {index}")
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(index,)))


def _fits(xy: np.ndarray, radius: float, placed: list[tuple[np.ndarray, float]], cfg: ArenaConfig) -> bool:
    limit = cfg.half_size - radius - cfg.clearance
    if abs(xy[0]) > limit or abs(xy[1]) > limit:
        return False
    return all(np.linalg.norm(xy - other) > radius + r + cfg.clearance for other, r in placed)


def _uniform_in(region: tuple[float, float], radius: float, rng: np.random.Generator,
                placed: list[tuple[np.ndarray, float]], cfg: ArenaConfig,
                away_from: tuple[np.ndarray, float] | None = None) -> np.ndarray:
    """A point uniform on x and y over ``region`` (fractions of half_size) that fits; at least
    ``away_from``'s distance from its point, if given. Rejection: the draws depend on the arena alone."""
    low, high = region[0] * cfg.half_size, region[1] * cfg.half_size
    for _ in range(cfg.max_tries):
        xy = rng.uniform(low, high, size=2)
        far_enough = away_from is None or np.linalg.norm(xy - away_from[0]) >= away_from[1]
        if far_enough and _fits(xy, radius, placed, cfg):
            return xy
    raise RuntimeError(f"could not place an object in region {region} after {cfg.max_tries} tries")


def generate_arena(cfg: ArenaConfig, seed: int, index: int, layout: str = PAPER_LAYOUT) -> ArenaLayout:
    """Victim first, then agent (where ``layout`` puts them), then boxes at N(0, sigma); nothing
    overlaps (circumscribed circles). The paper's layout draws exactly as it always did."""
    rule = layout_named(layout)
    rng = arena_rng(seed, index)
    robot_radius = epuck.BODY_RADIUS
    placed: list[tuple[np.ndarray, float]] = []
    victim = _uniform_in(rule.victim_region, robot_radius, rng, placed, cfg)
    placed.append((victim, robot_radius))
    agent = _uniform_in(rule.agent_region, robot_radius, rng, placed, cfg,
                        away_from=(victim, rule.min_distance) if rule.min_distance > 0 else None)
    placed.append((agent, robot_radius))
    agent_yaw = float(rng.uniform(-math.pi, math.pi))
    box_radius = cfg.obstacle_size * math.sqrt(2.0) / 2.0
    obstacles: list[Obstacle] = []
    for _ in range(cfg.num_obstacles):
        for _ in range(cfg.max_tries):
            # Clipped inside the walls, as the paper's "clipped" normal placement.
            limit = cfg.half_size - box_radius - cfg.clearance
            xy = np.clip(rng.normal(0.0, cfg.obstacle_sigma, size=2), -limit, limit)
            if _fits(xy, box_radius, placed, cfg):
                break
        else:
            raise RuntimeError(f"could not place obstacle {len(obstacles)} after {cfg.max_tries} tries")
        placed.append((xy, box_radius))
        obstacles.append(Obstacle(float(xy[0]), float(xy[1]), float(rng.uniform(0.0, math.pi / 2)),
                                  cfg.obstacle_size))
    return ArenaLayout(seed, index, (float(victim[0]), float(victim[1])), (float(agent[0]), float(agent[1])),
                       agent_yaw, tuple(obstacles), layout or PAPER_LAYOUT)

"""Arena layouts: where the victim, the agent and the boxes go. Pure numpy, no physics.

A layout is a pure function of (seed, index): the same pair always gives the same arena, whatever
else has happened, which is what makes a resumed training run follow the same trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sar_msgs_py import epuck
from sar_sim.config import ArenaConfig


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

    def distance_to_victim(self) -> float:
        return math.dist(self.agent_xy, self.victim_xy)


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
                placed: list[tuple[np.ndarray, float]], cfg: ArenaConfig) -> np.ndarray:
    for _ in range(cfg.max_tries):
        xy = rng.uniform(region[0], region[1], size=2)
        if _fits(xy, radius, placed, cfg):
            return xy
    raise RuntimeError(f"could not place an object in region {region} after {cfg.max_tries} tries")


def generate_arena(cfg: ArenaConfig, seed: int, index: int) -> ArenaLayout:
    """Victim first, then agent, then boxes at N(0, sigma); nothing overlaps (circumscribed circles)."""
    rng = arena_rng(seed, index)
    robot_radius = epuck.BODY_RADIUS
    placed: list[tuple[np.ndarray, float]] = []
    victim = _uniform_in(cfg.victim_region, robot_radius, rng, placed, cfg)
    placed.append((victim, robot_radius))
    agent = _uniform_in(cfg.agent_region, robot_radius, rng, placed, cfg)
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
                       agent_yaw, tuple(obstacles))

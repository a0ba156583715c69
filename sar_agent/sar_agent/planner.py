"""A privileged teacher: a shortest-path planner over the true map (pure numpy, no ROS, no physics).

It knows what no camera-only agent may: the arena's boxes, the victim's position and the robot's
pose. So it is never a policy to deploy; it is the teacher a camera-only student learns from in
simulation ("learning by cheating", Chen et al. 2019), and the ceiling every learner is measured
against. Its rule:

1. A grid of ``resolution`` m over the floor. Each cell costs its length to cross; cells the
   robot's centre should not be in (inside a box or wall grown by the robot's radius plus
   ``blocked_margin``) cost ``blocked_cost`` times more, and cells within ``clearance`` beyond those
   ``near_cost`` times more: finite, so a robot that starts pressed against a box still has a way out.
2. The cost to go from every cell to the victim (cells within ``goal_radius`` of it), by a
   wavefront over the 8 neighbours, once per arena.
3. Each step, every sequence of ``horizon`` actions is rolled out with the ideal differential-drive
   kinematics of one control period each; the first action of the sequence whose end has the
   lowest cost to go, plus ``heading_weight`` times how far the robot then faces away from the
   way down, is taken. A sequence that drives the robot's centre further into a grown box than
   it already is (``push_tolerance``) is out: the robot would push against the box, not move.
   Turning on the spot never is, so some sequence always remains.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from sar_agent.task import ACTIONS
from sar_msgs_py import epuck
from sar_msgs_py.epuck import wheels_to_twist
from sar_sim.arena import ArenaLayout

_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class PlannerConfig:
    half_size: float = 1.0  # m, the floor spans [-half_size, half_size] (ArenaConfig.half_size)
    resolution: float = 0.02  # m per grid cell
    robot_radius: float = epuck.BODY_RADIUS  # m
    # m beyond the robot's radius that counts as blocked: a gap the grown boxes leave narrower than
    # this (twice) is one the robot wedges itself in rather than passes (its wheels stick out, the
    # grid is coarse), so no path goes through it.
    blocked_margin: float = 0.01
    clearance: float = 0.03  # m beyond the blocked zone that a path keeps from boxes and walls
    near_cost: float = 4.0  # cost factor of a cell within the clearance
    blocked_cost: float = 100.0  # cost factor of a cell the robot's centre cannot be in
    goal_radius: float = 0.1  # m from the victim: the task's reach_distance (0.15) with some margin
    control_period: float = 0.5  # s per action (SimConfig.control_period)
    horizon: int = 2  # actions looked ahead
    heading_weight: float = 0.05  # m of cost to go per rad of facing away from the way down
    push_tolerance: float = 0.005  # m deeper into a grown box that a rolled-out step may end

    def __post_init__(self) -> None:
        if not (self.half_size > 0 and 0 < self.resolution <= self.half_size / 4):
            raise ValueError("half_size must be positive and resolution at most a quarter of it")
        if not (self.robot_radius > 0 and self.goal_radius > 0 and self.control_period > 0):
            raise ValueError("robot_radius, goal_radius and control_period must be positive")
        if not (self.clearance >= 0 and self.blocked_margin >= 0):
            raise ValueError("clearance and blocked_margin must be >= 0")
        if not (1.0 <= self.near_cost <= self.blocked_cost):
            raise ValueError("cost factors must satisfy 1 <= near_cost <= blocked_cost")
        if not 1 <= self.horizon <= 3:
            raise ValueError(f"horizon must be 1, 2 or 3 actions, got {self.horizon}")
        if self.heading_weight < 0:
            raise ValueError("heading_weight must be >= 0")


def _rollout(pose: tuple[float, float, float], action: int, period: float) -> tuple[float, float, float]:
    """The pose after one control period of ``action`` (exact arc of the unicycle model)."""
    x, y, yaw = pose
    v, w = wheels_to_twist(ACTIONS[action].wheels)
    if abs(w) < 1e-9:
        return x + v * period * math.cos(yaw), y + v * period * math.sin(yaw), yaw
    radius, new_yaw = v / w, yaw + w * period
    return (x + radius * (math.sin(new_yaw) - math.sin(yaw)), y - radius * (math.cos(new_yaw) - math.cos(yaw)),
            new_yaw)


class PlannerTeacher:
    """The planner's action for a robot pose in one arena (``reset`` per arena, then ``act``)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        cells = round(2 * self.config.half_size / self.config.resolution)
        centres = -self.config.half_size + (np.arange(cells) + 0.5) * self.config.resolution
        self._x, self._y = np.meshgrid(centres, centres, indexing="ij")  # cost_to_go[i, j] at (x_i, y_j)
        self.cost_to_go = np.zeros((cells, cells))
        self.depth = np.zeros((cells, cells))  # m the robot's centre is inside a grown box or wall (< 0: outside)
        self._costs = np.ones((cells, cells))
        self._sequences = list(itertools.product(range(len(ACTIONS)), repeat=self.config.horizon))
        self._turning_sequences = [sequence for sequence in self._sequences if ACTIONS[sequence[0]].turns_on_the_spot]

    def reset(self, layout: ArenaLayout, goal_xy: tuple[float, float] | None = None) -> None:
        """The arena's boxes, and the way to ``goal_xy`` (default: its victim)."""
        self.depth = self._depth(layout)
        self._costs = self._cell_costs(self.depth)
        self.aim(layout.victim_xy if goal_xy is None else goal_xy)

    def share_map(self, other: PlannerTeacher) -> None:
        """The boxes of the arena ``other`` was reset on (read only, so shared); ``aim`` before acting."""
        self.depth, self._costs = other.depth, other._costs

    def aim(self, goal_xy: tuple[float, float]) -> None:
        """The way to another goal in the same arena (one wavefront; the boxes are kept)."""
        self.cost_to_go = self._wavefront(self._costs, goal_xy)

    def _depth(self, layout: ArenaLayout) -> np.ndarray:
        cfg = self.config
        # How far the robot's centre is inside a box grown by its radius (> 0: inside), per cell.
        depth = np.maximum(np.abs(self._x), np.abs(self._y)) - (cfg.half_size - cfg.robot_radius)
        for box in layout.obstacles:
            dx, dy = self._x - box.x, self._y - box.y
            c, s = math.cos(box.yaw), math.sin(box.yaw)
            along, across = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
            depth = np.maximum(depth, box.size / 2 + cfg.robot_radius - np.maximum(along, across))
        return depth

    def _cell_costs(self, depth: np.ndarray) -> np.ndarray:
        """Per-cell cost factor: 1 free, near_cost within the clearance, blocked_cost blocked."""
        cfg = self.config
        costs = np.ones_like(depth)
        costs[depth > -(cfg.blocked_margin + cfg.clearance)] = cfg.near_cost
        costs[depth > -cfg.blocked_margin] = cfg.blocked_cost
        return costs

    def _wavefront(self, costs: np.ndarray, goal_xy: tuple[float, float]) -> np.ndarray:
        """Cost to go to the goal cells from every cell (Bellman-Ford sweeps over the 8 neighbours,
        vectorised: each sweep relaxes every cell at once, until nothing changes)."""
        cfg = self.config
        distance = np.full(costs.shape, np.inf)
        distance[np.hypot(self._x - goal_xy[0], self._y - goal_xy[1]) <= cfg.goal_radius] = 0.0
        n = costs.shape[0]
        while True:
            padded = np.pad(distance, 1, constant_values=np.inf)
            best = distance.copy()
            for di, dj in _NEIGHBOURS:
                neighbour = padded[1 + di:1 + di + n, 1 + dj:1 + dj + n]
                step = cfg.resolution * math.hypot(di, dj) * costs  # leaving a cell costs its factor
                best = np.minimum(best, neighbour + step)
            if np.array_equal(best, distance):
                return distance
            distance = best

    def cost_at(self, x: float, y: float) -> float:
        """Cost to go at a point (bilinear between cell centres; outside the floor: its edge's)."""
        return self._bilinear(self.cost_to_go, x, y)

    def depth_at(self, x: float, y: float) -> float:
        return self._bilinear(self.depth, x, y)

    def _bilinear(self, grid: np.ndarray, x: float, y: float) -> float:
        cfg = self.config
        n = grid.shape[0]
        u = min(max((x + cfg.half_size) / cfg.resolution - 0.5, 0.0), n - 1.0)
        v = min(max((y + cfg.half_size) / cfg.resolution - 0.5, 0.0), n - 1.0)
        i, j = min(int(u), n - 2), min(int(v), n - 2)
        fu, fv = u - i, v - j
        return float((1 - fu) * (1 - fv) * grid[i, j] + fu * (1 - fv) * grid[i + 1, j]
                     + (1 - fu) * fv * grid[i, j + 1] + fu * fv * grid[i + 1, j + 1])

    def _heading_error(self, pose: tuple[float, float, float]) -> float:
        """How far (rad) the robot faces away from the steepest way down the cost to go."""
        x, y, yaw = pose
        h = self.config.resolution
        gx = self.cost_at(x + h, y) - self.cost_at(x - h, y)
        gy = self.cost_at(x, y + h) - self.cost_at(x, y - h)
        if gx == 0.0 and gy == 0.0:
            return 0.0
        return abs(math.remainder(math.atan2(-gy, -gx) - yaw, math.tau))

    def score(self, pose: tuple[float, float, float], sequence: tuple[int, ...]) -> float:
        """What a sequence of actions from ``pose`` ends at (lower is better; inf: it pushes into a box)."""
        depth = self.depth_at(pose[0], pose[1])
        for action in sequence:
            pose = _rollout(pose, action, self.config.control_period)
            end_depth = self.depth_at(pose[0], pose[1])
            if end_depth > max(depth, 0.0) + self.config.push_tolerance:
                return math.inf
            depth = end_depth
        return self.cost_at(pose[0], pose[1]) + self.config.heading_weight * self._heading_error(pose)

    def act(self, pose: tuple[float, float, float], turn_only: bool = False) -> int:
        """The first action of the best sequence from ``pose`` (x, y, yaw; REP 103); with
        ``turn_only``, of the best that begins with a turn on the spot (a robot that is stuck)."""
        sequences = self._turning_sequences if turn_only else self._sequences
        scores = [self.score(pose, sequence) for sequence in sequences]
        return sequences[int(np.argmin(scores))][0]

"""A privileged teacher that has to look for the victim (pure numpy, no ROS, no physics).

The planner (sar_agent.planner) heads for the victim from the first step, wherever it is hidden, so
where the camera does not show the victim its label depends on what the student cannot see. This
teacher knows the arena's boxes and the robot's pose, as the planner does, but takes the victim's
position only once the victim is in sight, so every label it gives is one a camera-only robot could
have reached the same way. Its rule:

1. In sight: the victim is in the camera's field of view, within ``sight_range``, with no box on the
   line between (the footprints of the true map), or the frame's own detector finds it (the baseline
   controller's, sar_agent.baseline). From then on, to the end of the episode, the planner's action.
2. Until then, a frontier search. A grid of ``cell`` m remembers which floor the camera has seen
   (in its field of view, within ``view_range``, no box on the line). The episode begins with
   ``look_turns`` turns on the spot (a look around). Then the teacher drives, by the planner's way, to
   the free cell it has not seen that is nearest to the robot, and picks the next one as soon as
   that one is seen, reached, or not reached within ``waypoint_steps``. When every free cell has been
   seen, the memory is cleared and the search starts over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sar_agent.baseline import victim_in_view
from sar_agent.planner import PlannerConfig, PlannerTeacher
from sar_agent.task import ACTIONS
from sar_msgs_py import epuck
from sar_sim.arena import ArenaLayout

TURN_LEFT = next(i for i, action in enumerate(ACTIONS) if action.name == "turn_left")


@dataclass(frozen=True)
class SearchConfig:
    look_turns: int = 10  # turns on the spot at the start (about 35 deg each: a revolution)
    sight_range: float = 1.5  # m within which a victim on a clear line in the field of view is seen
    view_range: float = 0.8  # m of floor ahead that a look counts as searched
    half_fov: float = epuck.CAMERA_HORIZONTAL_FOV / 2  # rad either side of the camera's axis
    cell: float = 0.1  # m, the searched-floor grid
    free_margin: float = 0.03  # m a waypoint keeps beyond the robot's radius from boxes and walls
    waypoint_steps: int = 40  # steps after which an unreached waypoint is given up
    reach_radius: float = 0.1  # m from a waypoint that counts as reached
    line_step: float = 0.03  # m between the points a line of sight is checked at

    def __post_init__(self) -> None:
        if self.look_turns < 0 or self.waypoint_steps < 1:
            raise ValueError("look_turns must be >= 0 and waypoint_steps >= 1")
        if not (self.sight_range > 0 and self.view_range > 0 and self.cell > 0 and self.line_step > 0):
            raise ValueError("sight_range, view_range, cell and line_step must be positive")
        if not 0 < self.half_fov < math.pi:
            raise ValueError(f"half_fov must be in (0, pi), got {self.half_fov}")
        if self.free_margin < 0 or self.reach_radius <= 0:
            raise ValueError("free_margin must be >= 0 and reach_radius positive")


class SearchTeacher:
    """``reset`` per arena, then ``act(pose, frame)`` each step."""

    def __init__(self, config: SearchConfig | None = None, planner: PlannerConfig | None = None) -> None:
        self.config = config or SearchConfig()
        self._to_victim = PlannerTeacher(planner)
        self._to_waypoint = PlannerTeacher(planner)
        half = self._to_victim.config.half_size
        cells = round(2 * half / self.config.cell)
        centres = -half + (np.arange(cells) + 0.5) * self.config.cell
        gx, gy = np.meshgrid(centres, centres, indexing="ij")
        self._cells = np.stack([gx.ravel(), gy.ravel()], axis=1)  # (N, 2) cell centres
        self._free = np.zeros(len(self._cells), dtype=bool)
        self._searched = np.zeros(len(self._cells), dtype=bool)
        self._victim = (0.0, 0.0)
        self.victim_found = False
        self._turns_left = 0
        self._waypoint: int | None = None
        self._waypoint_age = 0

    def reset(self, layout: ArenaLayout) -> None:
        self._to_victim.reset(layout)
        self._to_waypoint.share_map(self._to_victim)  # aimed at each waypoint as it is chosen
        radius = self._to_victim.config.robot_radius
        self._free = np.array([self._to_victim.depth_at(x, y) < -self.config.free_margin for x, y in self._cells])
        self._box_depth = self._to_victim.depth - radius  # > 0: inside a box or wall itself
        self._searched[:] = False
        self._victim = layout.victim_xy
        self.victim_found = False
        self._turns_left = self.config.look_turns
        self._waypoint, self._waypoint_age = None, 0

    def act(self, pose: tuple[float, float, float], frame: np.ndarray | None = None, turn_only: bool = False) -> int:
        """The action at ``pose``, ``frame`` being the camera's latest; ``turn_only``: a turn on the
        spot, the better one by the planner's rollout (a robot that is stuck)."""
        if not self.victim_found:
            self.victim_found = self.victim_in_sight(pose) or (frame is not None and victim_in_view(frame))
        if self.victim_found:
            return self._to_victim.act(pose, turn_only)
        self._searched |= self._in_view(pose, self._cells, self.config.view_range)
        if self._turns_left > 0:
            self._turns_left -= 1
            return TURN_LEFT
        if self._waypoint_done(pose):
            self._choose_waypoint(pose)
        self._waypoint_age += 1
        return self._to_waypoint.act(pose, turn_only)

    # --- sight ----------------------------------------------------------------------------
    def victim_in_sight(self, pose: tuple[float, float, float]) -> bool:
        """Whether the victim is in sight from ``pose`` (field of view, sight_range, a clear line)."""
        return bool(self._in_view(pose, np.array([self._victim]), self.config.sight_range)[0])

    def _in_view(self, pose: tuple[float, float, float], points: np.ndarray, reach: float) -> np.ndarray:
        """Which points the camera sees from ``pose``: in its field of view, within ``reach``, and no
        box or wall footprint on the straight line to them."""
        x, y, yaw = pose
        offsets = points - np.array([x, y])
        distances = np.hypot(offsets[:, 0], offsets[:, 1])
        bearings = np.abs(np.remainder(np.arctan2(offsets[:, 1], offsets[:, 0]) - yaw + math.pi, math.tau) - math.pi)
        candidates = (distances <= reach) & (bearings <= self.config.half_fov)
        if not candidates.any():
            return candidates
        samples = max(2, math.ceil(reach / self.config.line_step))
        fractions = np.linspace(0.0, 1.0, samples)[1:-1]  # the line, without its two ends
        along = np.array([x, y]) + fractions[None, :, None] * offsets[candidates][:, None, :]
        blocked = (self._depth_near(along) > 0).any(axis=1)
        visible = candidates.copy()
        visible[np.flatnonzero(candidates)[blocked]] = False
        return visible

    def _depth_near(self, points: np.ndarray) -> np.ndarray:
        """The box depth at the grid cell nearest each point (``points[..., 2]``)."""
        planner = self._to_victim.config
        n = self._box_depth.shape[0]
        index = np.clip(((points + planner.half_size) / planner.resolution).astype(int), 0, n - 1)
        return self._box_depth[index[..., 0], index[..., 1]]

    # --- the frontier ---------------------------------------------------------------------
    def _waypoint_done(self, pose: tuple[float, float, float]) -> bool:
        if self._waypoint is None:
            return True
        reached = math.dist(self._cells[self._waypoint], pose[:2]) <= self.config.reach_radius
        return reached or self._searched[self._waypoint] or self._waypoint_age >= self.config.waypoint_steps

    def _choose_waypoint(self, pose: tuple[float, float, float]) -> None:
        """The nearest free cell not yet searched (all searched: forget, and search again)."""
        unsearched = self._free & ~self._searched
        if self._waypoint is not None:
            unsearched[self._waypoint] = False  # given up or reached: not again this round
        if not unsearched.any():
            self._searched[:] = False
            unsearched = self._free.copy()
        candidates = np.flatnonzero(unsearched)
        distances = np.hypot(self._cells[candidates, 0] - pose[0], self._cells[candidates, 1] - pose[1])
        chosen = int(candidates[np.argmin(distances)])
        if self._waypoint is not None:
            self._searched[self._waypoint] = True
        self._waypoint, self._waypoint_age = chosen, 0
        self._to_waypoint.aim(tuple(self._cells[chosen]))

"""Who acts besides the learner, per robot: the baseline controller and the planner teacher (pure).

- ``mode baseline``: the camera-only controller drives every episode (sar_agent.baseline).
- Training with ``demo_episodes``: the teacher (``DQNConfig.teacher``) drives the first episodes.
- Training with ``teacher_labels`` / ``teacher_mix``: the map teacher (the planner, sar_agent.planner,
  or the search teacher, sar_agent.search_teacher) labels every step with its own action (with
  ``teacher_labels_in_view``, only the steps whose frame shows the victim), and takes the step
  itself with the chance ``teacher_mix`` at that episode; with ``teacher_escape``, where the robot
  did not move over its last step, its action is a turn on the spot.

The planner rebuilds the episode's arena from (arena seed, index, layout) with the default
``ArenaConfig``, as the simulator builds it; the victim's position the env reports checks that the
two agree (a simulator started with other arena sizes is refused; another box count is not seen).
"""

from __future__ import annotations

import math

import numpy as np

from sar_agent.baseline import VictimSeeker, victim_in_view
from sar_agent.dqn import BASELINE_TEACHER, MAP_TEACHERS, SEARCH_TEACHER, DQNConfig
from sar_agent.planner import PlannerTeacher
from sar_agent.search_teacher import SearchTeacher
from sar_agent.task import stalled
from sar_sim.arena import generate_arena
from sar_sim.config import ArenaConfig

VICTIM_TOLERANCE = 0.02  # m between the rebuilt arena's victim and the reported one (it settles on the floor)


class ArenaMismatch(RuntimeError):
    """The planner's arena is not the simulator's: it would teach the way through another arena."""


def teacher_mix_at(episode: int, cfg: DQNConfig) -> float:
    """DAgger's beta at a training episode: teacher_mix falling linearly to 0 at teacher_mix_episodes."""
    if cfg.teacher_mix_episodes <= 0 or episode >= cfg.teacher_mix_episodes:
        return 0.0
    return cfg.teacher_mix * (1.0 - episode / cfg.teacher_mix_episodes)


class Teachers:
    """The controllers a run needs, one per robot, each reset at its robot's episode start."""

    def __init__(self, robots: int, baseline_mode: bool, training: bool, cfg: DQNConfig,
                 arena_config: ArenaConfig | None = None) -> None:
        self.cfg = cfg
        demonstrating = training and cfg.demo_episodes > 0
        self.baseline_drives = baseline_mode or (demonstrating and cfg.teacher == BASELINE_TEACHER)
        self.planner_needed = training and cfg.teacher in MAP_TEACHERS and (
            demonstrating or cfg.teacher_labels or cfg.teacher_mix > 0)
        self._seekers = [VictimSeeker() for _ in range(robots)] if self.baseline_drives else []
        self._planners: list[PlannerTeacher | SearchTeacher] = []
        if self.planner_needed:
            map_teacher = SearchTeacher if cfg.teacher == SEARCH_TEACHER else PlannerTeacher
            self._planners = [map_teacher() for _ in range(robots)]
        self._arena_config = arena_config or ArenaConfig()
        self._last_poses: list[tuple[float, float, float] | None] = [None] * robots  # teacher_escape

    def begin(self, robot: int, training: bool, demonstration: bool, arena: tuple[int, int, str],
              victim_xy: tuple[float, float] | None) -> None:
        """Before an episode's first action: the controllers it uses start afresh (``arena``: the
        episode's seed, index and layout name; ``victim_xy``: where the env says the victim is)."""
        if self._seekers and (not training or demonstration):
            self._seekers[robot].reset()
        if self._planners and training:
            layout = generate_arena(self._arena_config, *arena)
            if victim_xy is None or math.dist(layout.victim_xy, victim_xy) > VICTIM_TOLERANCE:
                raise ArenaMismatch(
                    f"the planner teacher's arena {arena} has its victim at {layout.victim_xy}, the simulator reports "
                    f"{victim_xy}: the simulator builds other arenas (its arena parameters differ from the defaults)")
            self._planners[robot].reset(layout)
            self._last_poses[robot] = None

    def seeker_action(self, robot: int, frame: np.ndarray) -> int:
        return self._seekers[robot].act(frame)

    def planner_label(self, robot: int, training: bool, pose: tuple[float, float, float] | None,
                      frame: np.ndarray) -> int:
        """The map teacher's action at ``pose`` (the search teacher also looks at ``frame``, the
        latest camera frame) for a training step (-1: no map teacher, or no pose)."""
        if not (self._planners and training) or pose is None:
            return -1
        last, self._last_poses[robot] = self._last_poses[robot], pose
        stuck = self.cfg.teacher_escape and last is not None and stalled(last, pose)
        teacher = self._planners[robot]
        if isinstance(teacher, SearchTeacher):
            return teacher.act(pose, frame, stuck)
        return teacher.act(pose, stuck)

    def stored_label(self, planner_action: int, frame: np.ndarray) -> int:
        """The label replay keeps for a step: the planner's action, or -1 where teacher_labels_in_view
        leaves the step unlabelled (its frame does not show the victim)."""
        if planner_action >= 0 and self.cfg.teacher_labels_in_view and not victim_in_view(frame):
            return -1
        return planner_action

    def planner_takes(self, episode: int, step: int) -> bool:
        """Whether the planner takes this training step (teacher_mix). The draw is a pure function of
        (seed, episode, step), so a resumed or re-run episode draws the same."""
        beta = teacher_mix_at(episode, self.cfg)
        if beta <= 0.0:
            return False
        return bool(np.random.default_rng([self.cfg.seed, episode, step, 0x7EAC]).random() < beta)

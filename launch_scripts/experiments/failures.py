"""How an evaluation episode ended: the failure modes of a greedy policy (pure, no ROS).

A deterministic policy in a static arena fails by repeating itself. Over the last ``window``
steps of an episode that did not reach the victim:

- ``pushing``: one driving action (forward or an arc) all the time while the robot barely moves:
  stuck against a box or a wall, seeing the same view every step;
- ``turning``: only turns on the spot (left and right), the robot rotating back and forth;
- ``pinned``: barely moving but with mixed actions (in contact, e.g. turning against a box);
- ``wandering``: anything else (still driving around when the step limit ran out).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from sar_agent.task import ACTIONS

REACHED, PUSHING, TURNING, PINNED, WANDERING = "reached", "pushing", "turning", "pinned", "wandering"
MODES = (REACHED, PUSHING, TURNING, PINNED, WANDERING)
TURN_ACTIONS = frozenset(i for i, a in enumerate(ACTIONS) if a.wheels.left == -a.wheels.right)


@dataclass(frozen=True)
class FailureCriteria:
    window: int = 20  # last steps looked at
    still_distance: float = 0.02  # m: net displacement over the window below which the robot is "still"


def classify_episode(success: bool, actions: Sequence[int], positions: Sequence[tuple[float, float]],
                     criteria: FailureCriteria = FailureCriteria()) -> str:
    """``actions[i]`` taken before ``positions[i]`` was observed (one position per step)."""
    if success:
        return REACHED
    if len(actions) != len(positions):
        raise ValueError(f"{len(actions)} actions but {len(positions)} positions")
    if not actions:
        return WANDERING
    window = min(criteria.window, len(actions))
    recent = list(actions[-window:])
    (x0, y0), (x1, y1) = positions[-window], positions[-1]
    still = math.hypot(x1 - x0, y1 - y0) < criteria.still_distance
    if all(a in TURN_ACTIONS for a in recent):
        return TURNING
    if still and len(set(recent)) == 1:
        return PUSHING
    return PINNED if still else WANDERING


def count_modes(modes: Sequence[str]) -> dict[str, int]:
    counts = Counter(modes)
    return {mode: counts.get(mode, 0) for mode in MODES}

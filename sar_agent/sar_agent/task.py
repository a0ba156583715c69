"""The rescue task, computed from poses only (pure, no ROS, no physics).

Everything here needs just the robot's and the victim's positions, so it works unchanged with
ground truth from the simulator or with motion capture around a real e-puck.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sar_msgs_py.epuck import CAMERA_HORIZONTAL_FOV, MAX_WHEEL_SPEED, WheelSpeeds

FULL, HALF, QUARTER = MAX_WHEEL_SPEED, MAX_WHEEL_SPEED / 2.0, MAX_WHEEL_SPEED / 4.0


@dataclass(frozen=True)
class Action:
    name: str
    wheels: WheelSpeeds  # rad/s, held for one control period

    @property
    def turns_on_the_spot(self) -> bool:
        return self.wheels.left == -self.wheels.right != 0.0


# The paper does not list its actions; five wheel-speed pairs cover driving, arcs and turning on the
# spot. Over a 0.5 s control period: forward 6.3 cm; an arc 4.7 cm while turning 35 deg; a turn on
# the spot 35 deg (about 2/3 of the camera's 48 deg field of view, so a turn keeps part of the view).
ACTIONS: tuple[Action, ...] = (
    Action("forward", WheelSpeeds(FULL, FULL)),
    Action("forward_left", WheelSpeeds(HALF, FULL)),
    Action("forward_right", WheelSpeeds(FULL, HALF)),
    Action("turn_left", WheelSpeeds(-QUARTER, QUARTER)),
    Action("turn_right", WheelSpeeds(QUARTER, -QUARTER)),
)


@dataclass(frozen=True)
class TaskConfig:
    # Centre to centre. Two e-pucks touch at 0.074 m; 0.15 m leaves under 8 cm between them,
    # "at the victim" for a rescuer, and is reachable without pushing the victim.
    reach_distance: float = 0.15  # m
    reward_scale: float = 100.0  # paper eq. 3: reward = 100 * (last_d - current_d)
    max_steps: int = 1000  # 1000 in training, 400 in evaluation (paper)

    def __post_init__(self) -> None:
        if self.reach_distance <= 0 or self.max_steps <= 0:
            raise ValueError("reach_distance and max_steps must be positive")


def progress_reward(last_distance: float, distance: float, scale: float = 100.0) -> float:
    """Paper eq. 3: positive when the robot got closer to the victim."""
    return scale * (last_distance - distance)


@dataclass(frozen=True)
class StepOutcome:
    reward: float
    distance: float
    success: bool  # terminal: the robot reached the victim
    truncated: bool  # the step limit ran out first


class EpisodeTracker:
    """Distance bookkeeping of one episode: reward, success and truncation per step."""

    def __init__(self, config: TaskConfig, robot_xy: tuple[float, float], victim_xy: tuple[float, float]) -> None:
        self.config = config
        self.distance = math.dist(robot_xy, victim_xy)
        self.steps = 0
        self.total_reward = 0.0
        self.success = self.distance <= config.reach_distance

    def update(self, robot_xy: tuple[float, float], victim_xy: tuple[float, float]) -> StepOutcome:
        distance = math.dist(robot_xy, victim_xy)
        reward = progress_reward(self.distance, distance, self.config.reward_scale)
        self.distance = distance
        self.steps += 1
        self.total_reward += reward
        self.success = distance <= self.config.reach_distance
        truncated = not self.success and self.steps >= self.config.max_steps
        return StepOutcome(reward, distance, self.success, truncated)


@dataclass(frozen=True)
class StallCriteria:
    """When one control period left the robot where it was. Free, every action moves it at least
    4.7 cm (forward, arcs) or turns it 35 deg (arcs, turns on the spot), so a step under both
    thresholds means something blocks it: a box or a wall it pushes against."""

    min_displacement: float = 0.01  # m
    min_rotation: float = 0.1  # rad (5.7 deg)


def stalled(before: tuple[float, float, float], after: tuple[float, float, float],
            criteria: StallCriteria = StallCriteria()) -> bool:
    """Whether the robot neither moved nor turned between two poses (x, y, yaw)."""
    displacement = math.dist(before[:2], after[:2])
    rotation = abs(math.remainder(after[2] - before[2], math.tau))
    return displacement < criteria.min_displacement and rotation < criteria.min_rotation


# Auxiliary targets: ground truth a learner may predict from the image beside its Q-values during
# training (Mirowski et al. 2017: predicting what the task depends on shapes a camera-only encoder).
# Where the victim lies from the robot, and whether it is inside the camera's view cone (boxes may
# still hide it: occlusion is not checked). Deployment never needs them.
AUX_TARGET_NAMES = ("victim_bearing_cos", "victim_bearing_sin", "victim_distance", "victim_in_view_cone")
AUX_DISTANCE_SCALE = 2.0  # m, the arena's side: the distance target stays within about [0, 1.5]


def victim_targets(pose: tuple[float, float, float] | None, victim_xy: tuple[float, float] | None,
                   horizontal_fov: float = CAMERA_HORIZONTAL_FOV) -> tuple[float, ...]:
    """AUX_TARGET_NAMES for a robot pose (x, y, yaw; REP 103: yaw from x, counter-clockwise) and the
    victim's position; all NaN when either is unknown (a real robot without motion capture)."""
    if pose is None or victim_xy is None:
        return (math.nan,) * len(AUX_TARGET_NAMES)
    x, y, yaw = pose
    distance = math.dist((x, y), victim_xy)
    bearing = math.remainder(math.atan2(victim_xy[1] - y, victim_xy[0] - x) - yaw, math.tau)
    in_view = 1.0 if abs(bearing) <= horizontal_fov / 2.0 else 0.0
    return math.cos(bearing), math.sin(bearing), distance / AUX_DISTANCE_SCALE, in_view

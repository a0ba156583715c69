"""Frozen configuration of the simulator core. SI units throughout."""

from __future__ import annotations

from dataclasses import dataclass, field

from sar_msgs_py import epuck
from sar_sim.randomization import RandomizationConfig


@dataclass(frozen=True)
class ArenaConfig:
    """The paper's rescue arena: a 2 m x 2 m floor, 20 boxes. Where the victim and the agent go is
    the layout's (sar_sim.arena.LAYOUTS; the paper's: victim upper-left, agent lower-right)."""

    half_size: float = 1.0  # m; the floor spans [-half_size, half_size] on x and y
    wall_height: float = 0.1  # m, Webots RectangleArena default
    wall_thickness: float = 0.02  # m
    num_obstacles: int = 20
    obstacle_size: float = 0.1  # m, cube edge (Webots Box default)
    obstacle_sigma: float = 0.5  # m, obstacles at N(0, sigma) per axis (paper)
    clearance: float = 0.01  # m, minimum gap between spawned objects and to the walls
    max_tries: int = 1000  # rejection-sampling attempts per object before giving up

    def __post_init__(self) -> None:
        if self.half_size <= 0 or self.obstacle_size <= 0 or self.obstacle_sigma <= 0:
            raise ValueError("arena sizes and obstacle_sigma must be positive")
        if not 0 <= self.num_obstacles <= 200:
            raise ValueError(f"num_obstacles must be in [0, 200], got {self.num_obstacles}")


@dataclass(frozen=True)
class SimConfig:
    """Physics and camera of one simulated world."""

    # 0.5 s per action: the paper's shortest success (21 steps over >= ~1.3 m at the e-puck's
    # 0.126 m/s top speed) implies actions of about 0.5 s.
    control_period: float = 0.5  # s
    # 60 sub-steps per action and 10 solver iterations: the kinematics tests/unit/test_world.py
    # bounds, at a fraction of Bullet's default cost (docs/design.md, "The simulator").
    physics_hz: int = 120
    solver_iterations: int = 10
    image_width: int = epuck.CAMERA_WIDTH
    image_height: int = epuck.CAMERA_HEIGHT
    horizontal_fov: float = epuck.CAMERA_HORIZONTAL_FOV  # rad
    camera_near: float = epuck.CAMERA_NEAR  # m
    camera_far: float = 3.0  # m; the arena diagonal is 2.83 m
    max_wheel_speed: float = epuck.MAX_WHEEL_SPEED  # rad/s
    wheel_torque: float = 0.05  # N m per wheel motor
    dynamic_obstacles: bool = False  # rubble does not move for a 150 g robot
    obstacle_mass: float = 0.2  # kg, used only with dynamic_obstacles
    distinct_wall_colours: bool = True  # one colour per wall: a visual compass, as real rubble has
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    # What each arena's appearance is drawn from (sar_sim.randomization); off by default.
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def __post_init__(self) -> None:
        if not 0.01 <= self.control_period <= 10.0:
            raise ValueError(f"control_period must be in [0.01, 10] s, got {self.control_period}")
        if not 30 <= self.physics_hz <= 2000:
            raise ValueError(f"physics_hz must be in [30, 2000], got {self.physics_hz}")
        if not (8 <= self.image_width <= 1280 and 6 <= self.image_height <= 960):
            raise ValueError(f"image size {self.image_width}x{self.image_height} out of range")
        if not 1 <= self.solver_iterations <= 500:
            raise ValueError(f"solver_iterations must be in [1, 500], got {self.solver_iterations}")
        if not 0.1 <= self.horizontal_fov <= 3.0:
            raise ValueError(f"horizontal_fov must be in [0.1, 3.0] rad, got {self.horizontal_fov}")

    @property
    def substeps_per_control(self) -> int:
        return max(1, round(self.control_period * self.physics_hz))

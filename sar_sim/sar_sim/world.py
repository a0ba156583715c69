"""One headless PyBullet world: the arena, the e-puck, its camera. Imports no ROS.

Every PyBullet call names ``physicsClientId`` so several worlds can live in one process
(the gym-pybullet-drones pattern).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pybullet as pb

from sar_msgs_py import epuck
from sar_msgs_py.epuck import STOPPED, WheelSpeeds
from sar_sim.arena import ArenaLayout
from sar_sim.camera import vertical_fov
from sar_sim.config import SimConfig
from sar_sim.randomization import (
    Appearance,
    RandomizationConfig,
    apply_shift,
    camera_image,
    draw_appearance,
    frame_rng,
    motion_rng,
    nominal_appearance,
)

AXLE_HEIGHT = epuck.WHEEL_RADIUS  # base_link sits on the wheel axle


def appearance_for(config: SimConfig, seed: int, index: int, randomization: RandomizationConfig | None = None,
                   shift: str = "") -> Appearance:
    """Arena (seed, index)'s appearance: drawn from ``randomization`` (default: the config's own),
    then under ``shift`` ('' = none)."""
    nominal = nominal_appearance(config.distinct_wall_colours)
    drawn = draw_appearance(randomization or config.randomization, seed, index,
                            (config.image_width, config.image_height), nominal)
    return apply_shift(drawn, shift)


def urdf_path() -> Path:
    return Path(str(resources.files("sar_sim") / "data" / "epuck.urdf"))


@dataclass(frozen=True)
class RobotState:
    """Ground-truth planar state in the world-fixed ``odom`` frame."""

    x: float
    y: float
    yaw: float
    forward_speed: float  # m/s along the robot's x axis
    lateral_speed: float  # m/s along the robot's y axis
    yaw_rate: float  # rad/s


class World:
    """A PyBullet DIRECT world holding one arena layout at a time."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self._client = pb.connect(pb.DIRECT)
        self._total_substeps = 0
        self._robot = -1
        self._victim = -1
        self._wheel_joints: tuple[int, int] = (-1, -1)
        self._obstacles: list[int] = []
        self.layout: ArenaLayout | None = None
        self.appearance = nominal_appearance(config.distinct_wall_colours)
        self._frame_rng = self._motion_rng = np.random.default_rng(0)  # replaced at each reset
        # Commands not yet at the wheels (latency): (the substep they arrive at, wheel speeds).
        self._in_transit: deque[tuple[int, WheelSpeeds]] = deque()
        self._latency_substeps = 0
        aspect = config.image_width / config.image_height
        fov_deg = math.degrees(vertical_fov(config.horizontal_fov, config.image_width, config.image_height))
        self._projection = pb.computeProjectionMatrixFOV(fov_deg, aspect, config.camera_near,
                                                         config.camera_far, physicsClientId=self._client)

    # --- lifecycle -------------------------------------------------------------------------
    def reset(self, layout: ArenaLayout, appearance: Appearance | None = None) -> None:
        """Rebuild the world from scratch so its future depends on the layout (and the appearance)
        only, not on history. ``appearance`` defaults to the nominal one."""
        cid = self._client
        self.appearance = appearance or nominal_appearance(self.config.distinct_wall_colours)
        self._frame_rng, self._motion_rng = frame_rng(layout.seed, layout.index), motion_rng(layout.seed, layout.index)
        self._latency_substeps = round(self.appearance.latency * self.config.physics_hz)
        self._in_transit.clear()
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        pb.setTimeStep(1.0 / self.config.physics_hz, physicsClientId=cid)
        pb.setPhysicsEngineParameter(numSolverIterations=self.config.solver_iterations, physicsClientId=cid)
        self._build_floor_and_walls()
        self._obstacles = [self._add_box(o.x, o.y, o.yaw, o.size) for o in layout.obstacles]
        self._victim = self._add_epuck(*layout.victim_xy, yaw=0.0, fixed=True)
        for link in range(-1, pb.getNumJoints(self._victim, physicsClientId=cid)):
            pb.changeVisualShape(self._victim, link, rgbaColor=self.appearance.victim_rgba, physicsClientId=cid)
        self._robot = self._add_epuck(*layout.agent_xy, yaw=layout.agent_yaw, fixed=False)
        self._wheel_joints = self._configure_robot(self._robot)
        self.layout = layout
        # One settling period with the wheels stopped: the robot comes to rest on the floor, and the
        # first observation of the new arena gets a sim-time stamp of its own.
        self.step(STOPPED)

    def close(self) -> None:
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1

    # --- building --------------------------------------------------------------------------
    def _add_static_box(self, center: tuple[float, float, float], half: tuple[float, float, float],
                        rgba: tuple[float, ...], yaw: float = 0.0, mass: float = 0.0) -> int:
        cid = self._client
        collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
        orientation = pb.getQuaternionFromEuler((0.0, 0.0, yaw), physicsClientId=cid)
        return pb.createMultiBody(mass, collision, visual, basePosition=center,
                                  baseOrientation=orientation, physicsClientId=cid)

    def _build_floor_and_walls(self) -> None:
        arena = self.config.arena
        outer = arena.half_size + arena.wall_thickness
        self._add_static_box((0.0, 0.0, -0.005), (outer, outer, 0.005), self.appearance.floor_rgba)
        h, t = arena.wall_height / 2.0, arena.wall_thickness / 2.0
        offset = arena.half_size + t
        colours = self.appearance.wall_rgbas
        self._add_static_box((offset, 0.0, h), (t, outer, h), colours[0])
        self._add_static_box((-offset, 0.0, h), (t, outer, h), colours[1])
        self._add_static_box((0.0, offset, h), (outer, t, h), colours[2])
        self._add_static_box((0.0, -offset, h), (outer, t, h), colours[3])

    def _add_box(self, x: float, y: float, yaw: float, size: float) -> int:
        mass = self.config.obstacle_mass if self.config.dynamic_obstacles else 0.0
        half = size / 2.0
        return self._add_static_box((x, y, half), (half, half, half), self.appearance.obstacle_rgba, yaw=yaw,
                                    mass=mass)

    def _add_epuck(self, x: float, y: float, yaw: float, fixed: bool) -> int:
        cid = self._client
        orientation = pb.getQuaternionFromEuler((0.0, 0.0, yaw), physicsClientId=cid)
        return pb.loadURDF(str(urdf_path()), basePosition=(x, y, AXLE_HEIGHT + 1e-4),
                           baseOrientation=orientation, useFixedBase=fixed, physicsClientId=cid)

    def _configure_robot(self, robot: int) -> tuple[int, int]:
        cid = self._client
        joints = {pb.getJointInfo(robot, j, physicsClientId=cid)[1].decode(): j
                  for j in range(pb.getNumJoints(robot, physicsClientId=cid))}
        pb.changeDynamics(robot, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        for skid in ("front_skid_joint", "rear_skid_joint"):
            # The skids only hold the body level; they must not brake or steer it.
            pb.changeDynamics(robot, joints[skid], lateralFriction=0.0, rollingFriction=0.0,
                              spinningFriction=0.0, physicsClientId=cid)
        wheels = (joints["left_wheel_joint"], joints["right_wheel_joint"])
        for wheel in wheels:
            pb.changeDynamics(robot, wheel, lateralFriction=1.0, physicsClientId=cid)
        self._apply_wheels(STOPPED, wheels, robot)
        return wheels

    def _apply_wheels(self, speeds: WheelSpeeds, wheels: tuple[int, int], robot: int) -> None:
        torque = self.config.wheel_torque
        pb.setJointMotorControlArray(robot, list(wheels), pb.VELOCITY_CONTROL,
                                     targetVelocities=[speeds.left, speeds.right],
                                     forces=[torque, torque], physicsClientId=self._client)

    # --- stepping --------------------------------------------------------------------------
    def advance(self, speeds: WheelSpeeds, substeps: int) -> None:
        """Command the wheel speeds (clipped to the motor limit), then run ``substeps`` physics steps.

        The command reaches the wheels after the appearance's latency (at once by default); until
        then the wheels keep the command before it.
        """
        self._require_layout()
        noise = self.appearance.wheel_noise
        if noise:
            left, right = 1.0 + noise * self._motion_rng.standard_normal(2)
            speeds = WheelSpeeds(speeds.left * float(left), speeds.right * float(right))
        limit = self.config.max_wheel_speed
        clipped = WheelSpeeds(float(np.clip(speeds.left, -limit, limit)),
                              float(np.clip(speeds.right, -limit, limit)))
        now, end = self._total_substeps, self._total_substeps + substeps
        self._in_transit.append((now + self._latency_substeps, clipped))
        while now < end:
            while self._in_transit and self._in_transit[0][0] <= now:
                self._apply_wheels(self._in_transit.popleft()[1], self._wheel_joints, self._robot)
            until = min(self._in_transit[0][0], end) if self._in_transit else end
            for _ in range(until - now):
                pb.stepSimulation(physicsClientId=self._client)
            now = until
        self._total_substeps = end

    def step(self, speeds: WheelSpeeds) -> None:
        """One control period at the given wheel speeds."""
        self.advance(speeds, self.config.substeps_per_control)

    @property
    def sim_time_ns(self) -> int:
        """Simulated time since the world was created (it keeps running across resets)."""
        return self._total_substeps * 1_000_000_000 // self.config.physics_hz

    # --- sensing ---------------------------------------------------------------------------
    def robot_state(self) -> RobotState:
        self._require_layout()
        cid = self._client
        position, orientation = pb.getBasePositionAndOrientation(self._robot, physicsClientId=cid)
        linear, angular = pb.getBaseVelocity(self._robot, physicsClientId=cid)
        yaw = pb.getEulerFromQuaternion(orientation, physicsClientId=cid)[2]
        c, s = math.cos(yaw), math.sin(yaw)
        return RobotState(position[0], position[1], yaw, c * linear[0] + s * linear[1],
                          -s * linear[0] + c * linear[1], angular[2])

    def victim_xy(self) -> tuple[float, float]:
        self._require_layout()
        position, _ = pb.getBasePositionAndOrientation(self._victim, physicsClientId=self._client)
        return position[0], position[1]

    def distance_to_victim(self) -> float:
        state = self.robot_state()
        return math.dist((state.x, state.y), self.victim_xy())

    def in_contact(self) -> bool:
        """Whether the robot touches anything but the floor (an obstacle, a wall or the victim)."""
        contacts = pb.getContactPoints(bodyA=self._robot, physicsClientId=self._client)
        floor = 0  # the first body built in reset()
        return any(c[2] != floor for c in contacts)

    def render(self) -> np.ndarray:
        """The camera image as an HxWx3 uint8 array (ER_TINY_RENDERER: deterministic, CPU), rendered
        at the appearance's size and lit by its light, then through its frame effects."""
        self._require_layout()
        cid = self._client
        position, orientation = pb.getBasePositionAndOrientation(self._robot, physicsClientId=cid)
        rotation = np.array(pb.getMatrixFromQuaternion(orientation, physicsClientId=cid)).reshape(3, 3)
        mount = np.array([epuck.CAMERA_OFFSET[0], epuck.CAMERA_OFFSET[1], epuck.CAMERA_OFFSET[2] - AXLE_HEIGHT])
        eye = np.asarray(position) + rotation @ mount
        target = eye + rotation[:, 0]
        view = pb.computeViewMatrix(eye.tolist(), target.tolist(), rotation[:, 2].tolist(), physicsClientId=cid)
        camera_size = (self.config.image_width, self.config.image_height)
        width, height = self.appearance.render_size or camera_size
        # Explicit light arguments every time: TinyRenderer keeps the last ones it was given.
        _, _, rgba, _, _ = pb.getCameraImage(width, height, view, self._projection, shadow=0,
                                             renderer=pb.ER_TINY_RENDERER, flags=pb.ER_NO_SEGMENTATION_MASK,
                                             physicsClientId=cid, **self.appearance.lighting.renderer_arguments())
        rendered = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
        return camera_image(rendered, self.appearance, camera_size, self._frame_rng)

    def _require_layout(self) -> None:
        if self.layout is None:
            raise RuntimeError("World.reset(layout) must be called before stepping or sensing")

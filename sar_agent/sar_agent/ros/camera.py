"""``check_camera``: a robot's camera_info, read once, against the camera the policy was trained with."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import CameraInfo

from sar_agent.ros.config import RosEnvConfig
from sar_msgs_py.images import central_crop


@dataclass(frozen=True)
class CameraCheck:
    """The robot's camera (from camera_info) against the one the policy was trained with."""

    width: int
    height: int
    horizontal_fov: float  # rad, of the whole frame
    cropped_fov: float  # rad, of the part kept after the central crop to the trained aspect
    trained_aspect: float
    trained_fov: float

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def warnings(self) -> list[str]:
        lines = []
        if abs(self.aspect - self.trained_aspect) > 0.01 * self.trained_aspect:
            lines.append(f"camera is {self.width}x{self.height} (aspect {self.aspect:.3f}), the policy was trained "
                         f"at aspect {self.trained_aspect:.3f}: every frame is cropped centrally to "
                         f"{self.trained_aspect:.3f} before it is resized")
        if abs(self.cropped_fov - self.trained_fov) > 0.05 * self.trained_fov:
            lines.append(f"camera horizontal field of view is {self.cropped_fov:.3f} rad after the crop "
                         f"({math.degrees(self.cropped_fov):.1f} deg), the policy was trained with "
                         f"{self.trained_fov:.3f} rad ({math.degrees(self.trained_fov):.1f} deg): objects look "
                         f"{self.trained_fov / self.cropped_fov:.2f}x their trained size")
        return lines


def check_camera(msg: CameraInfo, config: RosEnvConfig) -> CameraCheck | None:
    """None when camera_info carries no usable intrinsics (fx <= 0 or no size)."""
    width, height, fx = int(msg.width), int(msg.height), float(msg.k[0]) if len(msg.k) else 0.0
    if width <= 0 or height <= 0 or not fx > 0:
        return None
    trained_aspect = config.image_width / config.image_height
    kept_width = central_crop(np.empty((height, width, 0), np.uint8), trained_aspect).shape[1]
    return CameraCheck(width, height, 2.0 * math.atan(width / (2.0 * fx)), 2.0 * math.atan(kept_width / (2.0 * fx)),
                       trained_aspect, config.trained_horizontal_fov)

"""Pinhole model of the e-puck camera (pure): intrinsics that match the FOV and image size."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def k_matrix(self) -> list[float]:
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    def p_matrix(self) -> list[float]:
        return [self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0]


def vertical_fov(horizontal_fov: float, width: int, height: int) -> float:
    """Square pixels: tan(v/2) = tan(h/2) * height / width."""
    return 2.0 * math.atan(math.tan(horizontal_fov / 2.0) * height / width)


def intrinsics(width: int, height: int, horizontal_fov: float) -> Intrinsics:
    focal = (width / 2.0) / math.tan(horizontal_fov / 2.0)
    return Intrinsics(width, height, focal, focal, (width - 1) / 2.0, (height - 1) / 2.0)

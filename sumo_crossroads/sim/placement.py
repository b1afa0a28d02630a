"""The model's guiding point (mid rear axle, yaw theta) <-> SUMO's vehicle position (centre of the
front bumper, navigational angle in degrees: 0 = north, clockwise)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Paper Table 1: wheelbase D = 2.5772 m, rear track l = 1.5103 m; overhangs and width are ours.
PAPER_WHEELBASE_M = 2.5772


@dataclass(frozen=True)
class EgoBody:
    """The ego's body in SUMO: length_m = rear_overhang_m + wheelbase_m + front_overhang_m."""

    wheelbase_m: float = PAPER_WHEELBASE_M
    front_overhang_m: float = 0.9
    rear_overhang_m: float = 0.8
    width_m: float = 1.8

    def __post_init__(self) -> None:
        for name in ("wheelbase_m", "width_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("front_overhang_m", "rear_overhang_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def length_m(self) -> float:
        return self.rear_overhang_m + self.wheelbase_m + self.front_overhang_m

    @property
    def rear_axle_to_front_m(self) -> float:
        return self.wheelbase_m + self.front_overhang_m


def sumo_angle(theta):
    """Yaw theta (rad, counter-clockwise from +x) -> SUMO angle (deg, clockwise from north)."""
    return np.mod(90.0 - np.degrees(theta), 360.0)


def yaw(angle_deg):
    """SUMO angle (deg, clockwise from north) -> yaw theta in (-pi, pi]."""
    theta = np.radians(90.0 - np.asarray(angle_deg, dtype=float))
    return np.pi - np.mod(np.pi - theta, 2.0 * np.pi)


def to_front_bumper(x, y, theta, rear_axle_to_front_m: float):
    """Guiding point (mid rear axle) -> (x_front, y_front, sumo_angle_deg); arrays or scalars.
    The body is aligned with the yaw theta (under Eq. 8 too, not theta + phi)."""
    return (
        x + rear_axle_to_front_m * np.cos(theta),
        y + rear_axle_to_front_m * np.sin(theta),
        sumo_angle(theta),
    )


def from_front_bumper(x_front, y_front, angle_deg, rear_axle_to_front_m: float):
    """SUMO position (front bumper) and angle -> guiding point (x, y, theta)."""
    theta = yaw(angle_deg)
    return (
        x_front - rear_axle_to_front_m * np.cos(theta),
        y_front - rear_axle_to_front_m * np.sin(theta),
        theta,
    )


def front_bumper_scalar(x: float, y: float, theta: float, rear_axle_to_front_m: float) -> tuple[float, float, float]:
    """`to_front_bumper` for plain floats (the per-step path: no numpy overhead)."""
    c, s = math.cos(theta), math.sin(theta)
    return x + rear_axle_to_front_m * c, y + rear_axle_to_front_m * s, (90.0 - math.degrees(theta)) % 360.0

"""The model's guiding point (x, y, yaw theta) <-> SUMO's vehicle position (centre of the
front bumper, navigational angle in degrees: 0 = north, clockwise)."""

from __future__ import annotations

import math

import numpy as np

def sumo_angle(theta):
    """Yaw theta (rad, counter-clockwise from +x) -> SUMO angle (deg, clockwise from north)."""
    return np.mod(90.0 - np.degrees(theta), 360.0)


def yaw(angle_deg):
    """SUMO angle (deg, clockwise from north) -> yaw theta in (-pi, pi]."""
    theta = np.radians(90.0 - np.asarray(angle_deg, dtype=float))
    return np.pi - np.mod(np.pi - theta, 2.0 * np.pi)


def to_front_bumper(x, y, theta, front_offset_m: float):
    """Guiding point -> (x_front, y_front, sumo_angle_deg); arrays or scalars. The body is
    aligned with the yaw theta (under Eq. 8 too, not theta + phi); front_offset_m is the distance
    from the guiding point forward to the front bumper (control.vehicle.front_offset_m)."""
    return (
        x + front_offset_m * np.cos(theta),
        y + front_offset_m * np.sin(theta),
        sumo_angle(theta),
    )


def from_front_bumper(x_front, y_front, angle_deg, front_offset_m: float):
    """SUMO position (front bumper) and angle -> guiding point (x, y, theta)."""
    theta = yaw(angle_deg)
    return (
        x_front - front_offset_m * np.cos(theta),
        y_front - front_offset_m * np.sin(theta),
        theta,
    )


def front_bumper_scalar(x: float, y: float, theta: float, front_offset_m: float) -> tuple[float, float, float]:
    """`to_front_bumper` for plain floats (the per-step path: no numpy overhead)."""
    c, s = math.cos(theta), math.sin(theta)
    return x + front_offset_m * c, y + front_offset_m * s, (90.0 - math.degrees(theta)) % 360.0

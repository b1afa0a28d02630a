"""Vehicle models, the virtual reference vehicle and the linear MPC path tracker (OSQP)."""

from .mpc import MpcController, MpcParams, QpData, condense, condensed_qp
from .reference import Reference
from .track import TrackResult, advance, r11_r15_like_path, reverse_mpc, stopping_speed, track, track_geared
from .vehicle import (MODELS, ActuatorParams, BicycleModel, PaperModel, VehicleParams, ackermann_angles,
                      actuator_jacobians, euler_jacobians, euler_step, rk4_step, steering_limit, vehicle_model)

__all__ = [
    "MODELS", "ActuatorParams", "BicycleModel", "MpcController", "MpcParams", "PaperModel", "QpData",
    "Reference", "TrackResult", "VehicleParams", "actuator_jacobians", "advance", "ackermann_angles", "condense",
    "condensed_qp", "euler_jacobians", "euler_step", "r11_r15_like_path", "reverse_mpc", "rk4_step",
    "steering_limit", "stopping_speed", "track", "track_geared", "vehicle_model",
]

"""The MPC driver for the SUMO ego: the paper's tracker (control.MpcController) plus the vehicle
model integrated over one period, behind the ego's driver seam (start / step)."""

from __future__ import annotations

import math

import numpy as np

from ..control import ActuatorParams, MpcController, MpcParams, VehicleParams, advance
from .ego import EgoState


class MpcDriver:
    """Drives `path` (a geometry Path) with the condensed MPC on the `model` ("paper" or
    "bicycle"). The controller is set up once here; each `step(state, v, dt)` is one call of
    `control.advance`, so a run in SUMO and `control.track` step the same closed loop.
    `lane_changes` ((s_start, s_end, side) each) are handed to the ego's gap acceptance."""

    def __init__(self, path, model: str = "paper", vehicle: VehicleParams = VehicleParams(),
                 mpc: MpcParams = MpcParams(), actuator: ActuatorParams | None = None,
                 lane_changes=(), strict: bool = False):
        self.path = path
        self.length = float(path.length)
        self.lane_changes = tuple(lane_changes)
        self.controller = MpcController(path, vehicle, mpc, model, strict)
        self.actuator = actuator
        self.phi_actual: float | None = None

    @property
    def sampling_period_s(self) -> float:
        return self.controller.mpc.sampling_period_s

    def start(self) -> EgoState:
        """The reference vehicle's pose at s = 0 (theta_ref, which differs from the path's tangent
        under the paper's model), steering phi_ref."""
        self.controller.reset()
        x, y, theta, phi, _kappa, _psi = (float(a) for a in self.controller.reference.at(0.0))
        self.phi_actual = phi if self.actuator is not None else None
        return EgoState(x, y, theta, 0.0, phi)

    def step(self, state: EgoState, v: float, dt: float) -> EgoState:
        if not math.isclose(dt, self.sampling_period_s, rel_tol=1e-9):
            raise ValueError(f"SUMO's step length {dt} s differs from the MPC's sampling period "
                             f"{self.sampling_period_s} s: start SUMO with --step-length {self.sampling_period_s}")
        phi, xyz, self.phi_actual, s, _offset = advance(
            self.controller, self.path, np.array((state.x, state.y, state.theta)), state.s, v,
            self.actuator, self.phi_actual)
        return EgoState(float(xyz[0]), float(xyz[1]), float(xyz[2]), float(s),
                        float(phi if self.phi_actual is None else self.phi_actual))

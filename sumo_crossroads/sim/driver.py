"""The MPC driver for the SUMO ego: the paper's tracker (control.MpcController) plus the vehicle
model integrated over one period, behind the ego's driver seam (start / step). A GearedPath is
driven piece by piece: reverse pieces at negative speed, braking to a standstill at each cusp."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..control import ActuatorParams, MpcController, MpcParams, VehicleParams, advance, reverse_mpc
from ..control.track import piece_reference
from ..control.vehicle import front_offset_m, vehicle_model
from .ego import EgoState

CUSP_DECEL_MPS2 = 1.0  # braking towards a cusp [m/s^2]
CUSP_CREEP_MPS = 0.2  # speed kept until the cusp is reached [m/s]
_AT_CUSP_M = 1e-6


class MpcDriver:
    """Drives `path` (a geometry Path or GearedPath) with the condensed MPC on the `model`
    ("paper" or "bicycle"). One controller per piece is set up here; each `step(state, v, dt)`
    is one call of `control.advance` on the current piece, so a run in SUMO and
    `control.track_geared` step the same closed loop. `v` is the speed magnitude the ego's
    safety layer allows; the driver applies the gear, slows to a creep before each cusp and
    stands still for the step in which it reaches it (then drives the next piece).
    `speed_mps` is the signed speed of the last step (0 at a cusp). `lane_changes`
    ((s_start, s_end, side) each) are handed to the ego's gap acceptance.

    Any SUMO step length dt: the controller and the plant keep their own period T
    (`mpc.sampling_period_s`) and run k = dt / T periods per `step`; when dt is not a
    multiple of T they run at the period nearest T that divides it, T' = dt / k (the controllers are
    rebuilt with T' at the first step of that length). `periods_per_step` and
    `sampling_period_s` say which; `max_steering_rate_rad_s` is the largest change of the
    steering per period driven so far, divided by the period."""

    def __init__(self, path, model: str = "paper", vehicle: VehicleParams = VehicleParams(),
                 mpc: MpcParams = MpcParams(), actuator: ActuatorParams | None = None,
                 lane_changes=(), strict: bool = False):
        self.path = path
        self.length = float(path.length)
        self.lane_changes = tuple(lane_changes)
        self.pieces = tuple(path.pieces) if hasattr(path, "pieces") else ((path, 1),)
        self.offsets = np.r_[0.0, np.cumsum([p.length for p, _ in self.pieces])]
        self._offsets = [float(o) for o in self.offsets]  # Python floats for the per-period scalar math
        self._lengths = [float(p.length) for p, _ in self.pieces]
        self._build = (model, vehicle, strict)
        self.front_offset_m = front_offset_m(vehicle_model(model, vehicle), vehicle)  # guiding point -> front bumper
        self._period0 = mpc.sampling_period_s  # the controller's own period T
        self.controllers = self._controllers(mpc)
        self.axle_offset_m = float(self.controllers[0].reference.axle_offset_m)
        self.path_front_offset_m = self.front_offset_m + self.axle_offset_m  # the path's point -> front bumper
        self.actuator = actuator
        self.phi_actual: float | None = None
        self.piece = 0
        self.speed_mps = 0.0
        self.periods_per_step = 1
        self._step_length = math.nan  # the SUMO step length the periods are set up for
        self._phi_last = 0.0
        self.max_steering_rate_rad_s = 0.0

    def _controllers(self, mpc: MpcParams) -> tuple[MpcController, ...]:
        model, vehicle, strict = self._build
        m = vehicle_model(model, vehicle)
        geared = len(self.pieces) > 1
        out = []
        for piece, gear in self.pieces:
            mpc_k = mpc if gear > 0 else reverse_mpc(mpc)
            ref = piece_reference(piece, gear, m, mpc_k.reference_ds_m, geared)
            out.append(MpcController(ref, vehicle, mpc_k, model, strict))
        return tuple(out)

    def build_step_rows(self) -> None:
        """Build the controllers' per-step rows at set-up (an ego stepping alone; a fleet's batch
        never needs them, so they are otherwise built at a controller's first step of its own)."""
        for c in self.controllers:
            c.build_step_rows()

    def set_step_length(self, dt: float) -> int:
        """Run k controller periods per step of dt seconds (k >= 1, dt / k the period nearest T
        that divides dt; k = dt / T when dt is a multiple of T), at T' = dt / k (the controllers rebuilt with it when it differs from T; the
        controllers' state restarts, so call it before driving). Returns k."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"step length must be a positive number of seconds, got {dt!r}")
        T = self._period0
        k = min({max(1, math.floor(dt / T)), max(1, math.ceil(dt / T))}, key=lambda n: (abs(dt / n - T), -n))
        period = dt / k
        if not math.isclose(period, self.sampling_period_s, rel_tol=1e-9):
            mpc = self.controllers[0].mpc
            self.controllers = self._controllers(replace(mpc, sampling_period_s=period))
            self.piece = 0
        self.periods_per_step, self._step_length = k, dt
        return k

    @property
    def controller(self) -> MpcController:
        """The controller of the piece being driven."""
        return self.controllers[self.piece]

    @property
    def failed_solves(self) -> int:
        """Failed QP solves over all pieces."""
        return sum(c.failed_solves for c in self.controllers)

    def reference_at(self, s):
        """(x_ref, y_ref, theta_ref, phi_ref, kappa_ref, psi) at progress s along the whole path
        (arrays), each from its piece's reference (the vehicle's heading on reverse pieces)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        k = np.clip(np.searchsorted(self.offsets, s, side="left") - 1, 0, len(self.pieces) - 1)
        out = [np.empty(s.shape) for _ in range(6)]
        for i, c in enumerate(self.controllers):
            m = k == i
            if m.any():
                for o, a in zip(out, c.reference.at_path_s(s[m] - self.offsets[i])):
                    o[m] = a
        return tuple(out)

    def lateral_offsets(self, x, y, theta, s) -> np.ndarray:
        """The signed lateral offset (left positive) from the path of the point that follows it
        (the guiding point, or the rear axle on a multi-point turn) for states (x, y, theta of the
        guiding point) at progress s along a run (arrays)."""
        a = self.axle_offset_m
        x, y, theta = (np.asarray(v, dtype=float) for v in (x, y, theta))
        points = np.column_stack([x - a * np.cos(theta), y - a * np.sin(theta)])
        return np.asarray(self.path.project(points, s_hint=np.asarray(s, dtype=float))[1], dtype=float)

    @property
    def sampling_period_s(self) -> float:
        return self.controllers[0].mpc.sampling_period_s

    def start(self) -> EgoState:
        """The reference vehicle's pose at s = 0 (theta_ref, which differs from the path's tangent
        under the paper's model), steering phi_ref."""
        for c in self.controllers:
            c.reset()
        self.piece, self.speed_mps = 0, 0.0
        x, y, theta, phi, _kappa, _psi = (float(a) for a in self.controller.reference.at(0.0))
        self.phi_actual = phi if self.actuator is not None else None
        self._phi_last = phi
        return EgoState(x, y, theta, 0.0, phi)

    def _speed(self, v: float, s_local: float) -> float:
        """The speed magnitude on the current piece: v, and before a cusp no more than the
        braking profile allows (down to the creep speed)."""
        if self.piece == len(self.pieces) - 1:
            return v
        left = self._lengths[self.piece] - s_local
        return min(v, max(math.sqrt(max(2.0 * CUSP_DECEL_MPS2 * left, 0.0)), CUSP_CREEP_MPS))

    def step(self, state: EgoState, v: float, dt: float) -> EgoState:
        """The state after dt seconds at speed magnitude v: `periods_per_step` controller periods
        (stopping at the end of the path)."""
        if dt != self._step_length:
            self.set_step_length(dt)
        T = self.controllers[0].mpc.sampling_period_s
        for _ in range(self.periods_per_step):
            state = self._period(state, v)
            rate = abs(state.phi - self._phi_last) / T
            if rate > self.max_steering_rate_rad_s:
                self.max_steering_rate_rad_s = rate
            self._phi_last = state.phi
            if state.s >= self.length - 1e-9:
                break
        return state

    def _period(self, state: EgoState, v: float) -> EgoState:
        """One controller period."""
        k = self.piece
        piece, gear = self.pieces[k]
        s_local = state.s - self._offsets[k]
        last = k == len(self.pieces) - 1
        if not last and s_local >= self._lengths[k] - _AT_CUSP_M:  # at the cusp: stand still, steer for the next piece
            self.piece = k + 1
            self.speed_mps = 0.0
            phi = float(self.controller.reference.at(0.0)[3])
            if self.phi_actual is not None:
                phi = self.phi_actual
            return EgoState(state.x, state.y, state.theta, self._offsets[k + 1], phi)
        signed = gear * self._speed(v, s_local)
        phi, (x, y, theta), self.phi_actual, s, _offset = advance(
            self.controller, piece, (state.x, state.y, state.theta), s_local, signed, self.actuator, self.phi_actual)
        if not last:
            s = min(s, self._lengths[k])
        self.speed_mps = signed
        return EgoState(x, y, theta, s + self._offsets[k], float(phi if self.phi_actual is None else self.phi_actual))

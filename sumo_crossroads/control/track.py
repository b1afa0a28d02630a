"""Closed-loop path tracking without SUMO: the MPC steering the RK4-integrated plant along a Path."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .mpc import MpcController, MpcParams
from .vehicle import ActuatorParams, VehicleParams, rk4_scalar, rk4_step


@dataclass(frozen=True)
class TrackResult:
    """Arrays over the steps k = 0..n-1 (state at t[k], steering applied over [t[k], t[k+1])).

    lateral_error: signed offset of the guiding point from the path (Path.project, left
    positive); s: its progress. phi: the commanded steering; phi_actual: the wheels' angle
    (equal to phi without an actuator). kappa: the curvature the model gives for phi_actual.
    """

    model: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    phi_actual: np.ndarray
    v: np.ndarray
    s: np.ndarray
    x_ref: np.ndarray
    y_ref: np.ndarray
    theta_ref: np.ndarray
    phi_ref: np.ndarray
    kappa_ref: np.ndarray
    kappa: np.ndarray
    lateral_error: np.ndarray
    max_abs_error: float
    rms_error: float
    failed_solves: int
    reached_end: bool
    final_state: np.ndarray | None = None  # (x, y, theta) after the last step


def advance(ctl: MpcController, path, state, s: float, v: float,
            actuator: ActuatorParams | None = None, phi_actual: float | None = None):
    """One sampling period of the closed loop: the MPC's steering for (state, s, v), the plant
    (RK4, with the actuator if given) over T, and the new progress and lateral offset
    (`progress`: Path.project hinted with s). s is the progress along `path` of the point that
    follows it (the controller's own progress along its reference is got from it). phi_actual,
    the wheels' angle, goes to the controller too (its actuator model uses it). Returns (phi,
    state, phi_actual, s, offset), the state a tuple of floats (x, y, theta); phi_actual is None
    without an actuator. `track()` and the SUMO ego's driver both step this (on floats: numpy
    costs more than the arithmetic of one vehicle)."""
    x, y, theta = float(state[0]), float(state[1]), float(state[2])
    phi = ctl.step((x, y, theta), ctl.reference.from_path_s(s), v, phi_actual)
    T = ctl.mpc.sampling_period_s
    if actuator is None:
        state = rk4_scalar(ctl.model, x, y, theta, float(phi), float(v), T)
    else:
        z, phi_actual = rk4_step(ctl.model, np.array((x, y, theta)), phi, v, T, actuator, phi_actual)
        state = (float(z[0]), float(z[1]), float(z[2]))
    s, e = progress(ctl.reference, path, state, s)
    return phi, state, phi_actual, s, e


def progress(ref, path, state, s_hint: float) -> tuple[float, float]:
    """(s, offset): the arc length along `path` and the signed lateral offset from it (left
    positive) of the point of a vehicle in `state` (x, y, theta of its guiding point) that follows
    the path (the guiding point itself, or the rear axle of a Reference.following_rear_axle), by
    Path.project_point hinted with s_hint."""
    x, y = ref.path_point(float(state[0]), float(state[1]), float(state[2]))
    return path.project_point(x, y, float(s_hint))


def track(path, speed: float | Callable[[float, float], float] = 3.0, model: str = "paper",
          vehicle: VehicleParams = VehicleParams(), mpc: MpcParams = MpcParams(),
          initial_offset: float = 0.0, initial_heading_error: float = 0.0,
          actuator: ActuatorParams | None = None, max_time_s: float | None = None,
          strict: bool = False, controller: MpcController | None = None, gear: int = 1,
          initial_state=None) -> TrackResult:
    """Drive `path` from its start (shifted `initial_offset` m to the left, heading off by
    `initial_heading_error` rad) until the guiding point's progress reaches the path's end.

    speed: m/s, constant or a function (t, s) -> v. The plant is the model integrated with RK4
    over each period T (with the steering actuator if given); the controller sees the progress
    s = Path.project of the guiding point, hinted with the previous s.
    gear -1: `path` is a reverse piece in its direction of travel (GearedPath), driven at -speed
    (the controller's reference built with that gear). initial_state (x, y, theta): start there
    instead (e.g. where the previous piece ended).
    """
    if controller is None and gear != 1:
        from .reference import Reference
        from .vehicle import vehicle_model

        controller = MpcController(Reference.from_path(path, vehicle_model(model, vehicle), mpc.reference_ds_m, gear),
                                   vehicle, mpc, model, strict)
    ctl = controller if controller is not None else MpcController(path, vehicle, mpc, model, strict)
    ctl.reset()
    ref, m, T = ctl.reference, ctl.model, ctl.mpc.sampling_period_s
    speed_of = speed if callable(speed) else (lambda t, s, v=float(speed): v)
    if max_time_s is None:
        v0 = float(speed) if not callable(speed) else 1.0
        max_time_s = 3.0 * path.length / max(v0, 0.1) + 30.0
    n_max = int(math.ceil(max_time_s / T))

    x0, y0, th0, phi0, _, psi0 = (float(a) for a in ref.at(0.0))
    state = np.array([x0 - initial_offset * math.sin(psi0), y0 + initial_offset * math.cos(psi0),
                      th0 + initial_heading_error])
    if initial_state is not None:
        state = np.array(initial_state, dtype=float)[:3]
    phi_act = phi0 if actuator is not None else None
    rec = {k: [] for k in ("t", "x", "y", "theta", "phi", "phi_actual", "v", "s", "e")}
    s, end = 0.0, path.length
    s, e = progress(ref, path, state, s)
    reached = False
    for k in range(n_max):
        t = k * T
        if s >= end:
            reached = True
            break
        v = gear * float(speed_of(t, s))
        phi, new_state, new_phi_act, new_s, new_e = advance(ctl, path, state, s, v, actuator, phi_act)
        for key, val in zip(rec, (t, state[0], state[1], state[2], phi,
                                  phi if actuator is None else phi_act, v, s, e)):
            rec[key].append(float(val))
        state, phi_act, s, e = new_state, new_phi_act, new_s, new_e

    arr = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    x_ref, y_ref, theta_ref, phi_ref, kappa_ref, _ = ref.at_path_s(arr["s"])
    err = arr.pop("e")
    return TrackResult(
        model=m.name, **arr, x_ref=x_ref, y_ref=y_ref, theta_ref=theta_ref, phi_ref=phi_ref,
        kappa_ref=kappa_ref, kappa=np.asarray(m.curvature(arr["phi_actual"]), dtype=float),
        lateral_error=err,
        max_abs_error=float(np.max(np.abs(err))) if err.size else 0.0,
        rms_error=float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0,
        failed_solves=ctl.failed_solves, reached_end=reached, final_state=np.array(state[:3], dtype=float))


def stopping_speed(speed: float, length: float, decel_mps2: float = 1.0, creep_mps: float = 0.2):
    """A speed profile (t, s) -> v for one piece of `length` m ending at a standstill (a cusp):
    `speed`, braking at decel_mps2 to reach creep_mps at the end (so the end is reached; the
    next piece starts from a stop)."""
    return lambda t, s: min(speed, max(math.sqrt(max(2.0 * decel_mps2 * (length - s), 0.0)), creep_mps))


REVERSE_HORIZON = 10  # MPC steps at least, on reverse pieces


def reverse_mpc(mpc: MpcParams) -> MpcParams:
    """The MPC for a reverse piece: a horizon of at least REVERSE_HORIZON steps. Reversing, the
    paper's model (Eq. 8, guiding point between the axles, phi acting as its slip) has a
    right-half-plane zero at 2 |v| / D (the point first swings the wrong way): with the paper's
    N = 5 (0.25 s) the loop diverges; 10 steps (0.5 s) hold it (measured: a 0.3 m offset on a
    straight reverse at 2 m/s decays; with N = 5 it grows past 10 m)."""
    return replace(mpc, horizon=max(mpc.horizon, REVERSE_HORIZON))


def track_geared(path, speed: float = 3.0, model: str = "paper", vehicle: VehicleParams = VehicleParams(),
                 mpc: MpcParams = MpcParams(), decel_mps2: float = 1.0, **kwargs) -> list[TrackResult]:
    """Drive a GearedPath (or a Path) piece by piece: each piece with its own controller (reverse
    pieces at negative speed), braking to a stop at each cusp (stopping_speed), the next piece
    starting from the state where the previous one ended. One TrackResult per piece (s local to
    the piece). A GearedPath's pieces are followed by the rear axle (`piece_reference`)."""
    from .vehicle import vehicle_model

    pieces = path.pieces if hasattr(path, "pieces") else ((path, 1),)
    m = vehicle_model(model, vehicle)
    results, state = [], None
    for k, (piece, gear) in enumerate(pieces):
        last = k == len(pieces) - 1
        mpc_k = mpc if gear > 0 else reverse_mpc(mpc)
        ctl = MpcController(piece_reference(piece, gear, m, mpc_k.reference_ds_m, len(pieces) > 1),
                            vehicle, mpc_k, model, kwargs.get("strict", False))
        v = speed if last else stopping_speed(speed, piece.length, decel_mps2)
        r = track(piece, v, model, vehicle, mpc_k, gear=gear, initial_state=state, controller=ctl, **kwargs)
        results.append(r)
        if not r.reached_end or r.x.size == 0:
            break
        state = r.final_state
    return results


def piece_reference(piece, gear: int, model, ds: float, geared: bool):
    """The reference of one piece (a Path in its direction of travel, `gear` +1 or -1): the
    guiding point following it (Reference.from_path), or, for the pieces of a multi-point turn
    (`geared`), the rear axle following it (Reference.following_rear_axle). At a cusp the wheels
    turn at a standstill, so the yaw the vehicle arrives with must be the one the next piece starts
    with: that holds for the rear axle's path (the yaw is its heading), not for the path of Eq. 8's
    guiding point between the axles (its yaw lags the path driving forward and leads it reversing:
    0.22-0.25 rad apart at the cusp of a three-point turn in a 6.3 m street, which no steering
    closes standing still)."""
    from .reference import Reference

    build = Reference.following_rear_axle if geared else Reference.from_path
    return build(piece, model, ds, gear)


def r11_r15_like_path(kappa_max: float = 0.2, xc: float = 5.0):
    """A hand-built stand-in for the r11 -> r15 path of Figs. 11-14 (about 450 m): straights,
    lane changes (3 m over 15 m) and 90-degree turns left and right (xc 5 m)."""
    from ..geometry import Path, Pose, lane_change, turn

    pieces = [("line", 80.0), ("lc", 3.0), ("line", 20.0), ("turn", math.pi / 2), ("line", 95.0),
              ("turn", -math.pi / 2), ("line", 70.0), ("lc", -3.0), ("line", 20.0),
              ("turn", -math.pi / 2), ("line", 100.0)]
    path = None
    pose = Pose(-50.0, 100.0, 0.0)
    for kind, value in pieces:
        if kind == "line":
            part = Path.line(pose, value)
        elif kind == "lc":
            part = lane_change(pose, value, 15.0, kappa_max)
        else:
            part = turn(pose, value, xc, kappa_max)
        path = part if path is None else path + part
        pose = path.end_pose
    return path

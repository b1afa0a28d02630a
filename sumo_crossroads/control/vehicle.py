"""Vehicle parameters and the two kinematic models. The guiding point (x, y), the point the MPC
steers along the path, is where each model is referenced: midway between the axles for the paper's
Eq. 8 (phi is the slip angle of that point), the middle of the rear axle for the bicycle model.

A model is the continuous f(theta, phi, v) of x' = f; neither model depends on x or y and only
x', y' depend on theta, so the Euler Jacobians are A = I + T v [0 0 jt_x; 0 0 jt_y; 0 0 0] and
B = T v jp, with jt and jp the per-unit-speed derivatives returned by `jac_theta` / `jac_phi`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter, lfiltic

from ..errors import ControlError

MODELS = ("paper", "bicycle")


@dataclass(frozen=True)
class VehicleParams:
    """Table 1 (D, l, kappa_max) plus the body size SUMO needs."""

    wheelbase_m: float = 2.5772
    rear_track_m: float = 1.5103
    kappa_max: float = 0.2
    length_m: float = 4.5
    width_m: float = 1.8
    rear_overhang_m: float = 0.9

    def __post_init__(self) -> None:
        for name in ("wheelbase_m", "rear_track_m", "kappa_max", "length_m", "width_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"VehicleParams.{name} must be a positive finite number, got {value!r}")
        if not (0 <= self.rear_overhang_m and self.rear_overhang_m + self.wheelbase_m <= self.length_m):
            raise ValueError(
                "VehicleParams: need 0 <= rear_overhang_m and rear_overhang_m + wheelbase_m <= length_m, "
                f"got {self.rear_overhang_m!r} + {self.wheelbase_m!r} > {self.length_m!r}"
            )

    @property
    def front_bumper_offset_m(self) -> float:
        """Distance from the middle of the rear axle forward to the front bumper (SUMO's x, y)."""
        return self.length_m - self.rear_overhang_m


@dataclass(frozen=True)
class ActuatorParams:
    """Steering actuator in the plant (beyond the paper): first-order lag with a rate limit."""

    rate_limit_rad_s: float = 0.5
    time_constant_s: float = 0.1

    def __post_init__(self) -> None:
        if not (self.rate_limit_rad_s > 0):
            raise ValueError(f"ActuatorParams.rate_limit_rad_s must be > 0, got {self.rate_limit_rad_s!r}")
        if not (math.isfinite(self.time_constant_s) and self.time_constant_s > 0):
            raise ValueError(f"ActuatorParams.time_constant_s must be > 0, got {self.time_constant_s!r}")


@dataclass(frozen=True)
class PaperModel:
    """Eq. 8 as printed: the guiding point moves along theta + phi, theta' = (2 v / D) sin(phi)."""

    wheelbase_m: float
    name: str = "paper"

    def guiding_point_ahead_of_rear_axle_m(self) -> float:
        """Eq. 8 is the kinematic bicycle referenced midway between the axles (l_r = l_f = D / 2):
        the rear axle moves along theta, that point along theta + phi."""
        return 0.5 * self.wheelbase_m

    def f(self, theta, phi, v):
        a = theta + phi
        return v * np.cos(a), v * np.sin(a), (2.0 * v / self.wheelbase_m) * np.sin(phi)  # Eq. 8

    def f_scalar(self, theta: float, phi: float, v: float) -> tuple[float, float, float]:
        """`f` on Python floats (the per-step plant)."""
        a = theta + phi
        return v * math.cos(a), v * math.sin(a), (2.0 * v / self.wheelbase_m) * math.sin(phi)

    def curvature(self, phi):
        return 2.0 * np.sin(phi) / self.wheelbase_m

    def steering(self, kappa):
        return np.arcsin(np.asarray(kappa) * self.wheelbase_m / 2.0)

    def slip(self, phi):
        """Angle from the heading theta to the guiding point's direction of motion."""
        return phi

    def path_steering(self, kappa, ds: float, gear: int = 1):
        """The steering along a path sampled every ds m (curvature kappa along the driven arc
        length) under which the guiding point follows it exactly: with the direction of motion
        theta + phi (plus pi reversing) along the path's tangent, d(phi)/ds = kappa - gear 2 sin(phi) / D.
        That is a lag behind asin(gear kappa D / 2) over D / 2 m driving forward (integrated from
        the steady steering at the start) and a lead reversing (the same equation is unstable
        forward in s; integrated backward from the steady steering at the end). Trapezoidal steps
        of the linear part, the small rest sin(phi) - phi iterated."""
        kappa = np.asarray(kappa, dtype=float)
        a = 2.0 / self.wheelbase_m
        k = kappa if gear > 0 else kappa[::-1]  # reversing: s backward and phi -> -phi
        phi = np.arcsin(np.clip(k / a, -1.0, 1.0))
        h = 0.5 * a * ds
        b, c = np.array([0.5 * ds, 0.5 * ds]) / (1.0 + h), np.array([1.0, -(1.0 - h) / (1.0 + h)])
        for _ in range(3):  # d(phi)/ds + a phi = k - a (sin(phi) - phi)
            f = k - a * (np.sin(phi) - phi)
            phi0 = float(np.arcsin(np.clip(k[0] / a, -1.0, 1.0)))
            zi = lfiltic(b, c, [phi0], [f[0]])
            phi = lfilter(b, c, f, zi=zi)[0]
            phi[0] = phi0
        return phi if gear > 0 else -phi[::-1]

    def jac_theta(self, theta, phi):
        a = theta + phi
        return -np.sin(a), np.cos(a)  # Eq. 14 column 3, divided by v T

    def jac_phi(self, theta, phi):
        a = theta + phi
        return -np.sin(a), np.cos(a), 2.0 * np.cos(phi) / self.wheelbase_m  # Eq. 15 divided by v T


@dataclass(frozen=True)
class BicycleModel:
    """Rear-axle kinematic bicycle: x' = v cos(theta), y' = v sin(theta), theta' = v tan(phi) / D."""

    wheelbase_m: float
    name: str = "bicycle"

    def guiding_point_ahead_of_rear_axle_m(self) -> float:
        return 0.0

    def f(self, theta, phi, v):
        return v * np.cos(theta), v * np.sin(theta), v * np.tan(phi) / self.wheelbase_m

    def f_scalar(self, theta: float, phi: float, v: float) -> tuple[float, float, float]:
        """`f` on Python floats (the per-step plant)."""
        return v * math.cos(theta), v * math.sin(theta), v * math.tan(phi) / self.wheelbase_m

    def curvature(self, phi):
        return np.tan(phi) / self.wheelbase_m  # Eq. 10

    def steering(self, kappa):
        return np.arctan(np.asarray(kappa) * self.wheelbase_m)  # Eq. 11

    def slip(self, phi):
        return np.zeros_like(np.asarray(phi, dtype=float))

    def path_steering(self, kappa, ds: float, gear: int = 1):
        """The steering along a path sampled every ds m that follows it exactly: Eq. 11 of
        gear * kappa (theta' = kappa |v| with v < 0 reversing)."""
        return self.steering(gear * np.asarray(kappa, dtype=float))

    def jac_theta(self, theta, phi):
        return -np.sin(theta), np.cos(theta)

    def jac_phi(self, theta, phi):
        zero = np.zeros_like(np.asarray(theta + phi, dtype=float))
        return zero, zero, 1.0 / (self.wheelbase_m * np.cos(phi) ** 2)


def vehicle_model(name: str, vehicle: VehicleParams = VehicleParams()) -> PaperModel | BicycleModel:
    """The model called `name` ("paper" or "bicycle") for this vehicle."""
    if name == "paper":
        return PaperModel(vehicle.wheelbase_m)
    if name == "bicycle":
        return BicycleModel(vehicle.wheelbase_m)
    raise ValueError(f"unknown vehicle model {name!r}; choose one of {', '.join(MODELS)}")


def front_offset_m(model, vehicle: VehicleParams) -> float:
    """Distance from the model's guiding point forward (along the yaw theta) to the front bumper,
    SUMO's position of a vehicle."""
    return vehicle.front_bumper_offset_m - model.guiding_point_ahead_of_rear_axle_m()


def steering_limit(model, vehicle: VehicleParams) -> float:
    """u_max: the steering that gives kappa_max in this model."""
    if model.name == "paper" and vehicle.kappa_max * vehicle.wheelbase_m / 2.0 >= 1.0:
        raise ControlError(
            f"kappa_max {vehicle.kappa_max} 1/m is beyond the paper model's reach 2/D = "
            f"{2.0 / vehicle.wheelbase_m:.4f} 1/m"
        )
    return float(model.steering(vehicle.kappa_max))


def euler_step(model, state, phi, v, T):
    """The discrete model the MPC linearises: x(k+1) = x(k) + T f(x(k), u(k))."""
    x, y, theta = state
    dx, dy, dth = model.f(theta, phi, v)
    return np.array([x + T * dx, y + T * dy, theta + T * dth])


def euler_jacobians(model, theta_ref, phi_ref, v, T):
    """A(k), B(k) of the Euler-discretised model at (theta_ref, phi_ref): arrays (n, 3, 3), (n, 3)."""
    theta_ref = np.atleast_1d(np.asarray(theta_ref, dtype=float))
    phi_ref = np.broadcast_to(np.asarray(phi_ref, dtype=float), theta_ref.shape)
    n = theta_ref.shape[0]
    A = np.tile(np.eye(3), (n, 1, 1))
    jt_x, jt_y = model.jac_theta(theta_ref, phi_ref)
    A[:, 0, 2] = v * T * jt_x
    A[:, 1, 2] = v * T * jt_y
    B = v * T * np.stack(np.broadcast_arrays(*model.jac_phi(theta_ref, phi_ref)), axis=-1)
    return A, B


def actuator_jacobians(A, B, T, tau):
    """A~ (n, 4, 4), B~ (n, 4) of the state augmented with the steering angle (beyond the paper):
    x~ = [ex, ey, etheta, phi_actual - phi_ref], input the commanded steering, the lag discretised
    like the model (Euler): phi(k+1) = phi(k) + (T / tau) (u(k) - phi(k))."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n, a = A.shape[0], T / tau
    At = np.zeros((n, 4, 4))
    At[:, :3, :3], At[:, :3, 3], At[:, 3, 3] = A, B, 1.0 - a
    Bt = np.zeros((n, 4))
    Bt[:, 3] = a
    return At, Bt


def rk4_scalar(model, x: float, y: float, th: float, phi: float, v: float, T: float) -> tuple[float, float, float]:
    """`rk4_step` without an actuator on floats: (x, y, theta) after one period T with phi held
    (f depends on theta only: 4 evaluations of the model's f_scalar)."""
    f = model.f_scalar
    dx1, dy1, dt1 = f(th, phi, v)
    dx2, dy2, dt2 = f(th + 0.5 * T * dt1, phi, v)
    dx3, dy3, dt3 = f(th + 0.5 * T * dt2, phi, v)
    dx4, dy4, dt4 = f(th + T * dt3, phi, v)
    c = T / 6.0
    return (x + c * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4), y + c * (dy1 + 2.0 * dy2 + 2.0 * dy3 + dy4),
            th + c * (dt1 + 2.0 * dt2 + 2.0 * dt3 + dt4))


def rk4_step(model, state, phi, v, T, actuator: ActuatorParams | None = None, phi_actual=None):
    """The plant: RK4 of the continuous model over one period with the command phi held.

    Without an actuator the wheels take phi at once and (x, y, theta) is returned. With one, the
    steering angle is a fourth state following phi with a first-order lag and a rate limit, and
    ((x, y, theta), phi_actual_new) is returned.
    """
    if actuator is None:
        return np.array(rk4_scalar(model, float(state[0]), float(state[1]), float(state[2]), float(phi), float(v), T))
    tau, rate = actuator.time_constant_s, actuator.rate_limit_rad_s

    def g(z):
        dx, dy, dth = model.f(z[2], z[3], v)
        return np.array([dx, dy, dth, min(max((phi - z[3]) / tau, -rate), rate)])

    z = np.array([*state, phi if phi_actual is None else phi_actual], dtype=float)
    k1 = g(z)
    k2 = g(z + 0.5 * T * k1)
    k3 = g(z + 0.5 * T * k2)
    k4 = g(z + T * k3)
    z = z + (T / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return z[:3], float(z[3])


def ackermann_angles(phi, model, vehicle: VehicleParams):
    """(phi_left, phi_right) front wheel angles for steering phi: corrected Eq. 21.

    phi_inner = atan(D / (R - l/2)), phi_outer = atan(D / (R + l/2)) with R = 1 / kappa(phi),
    written with the signed kappa so that straight driving (R infinite) is exact.
    """
    kappa = model.curvature(np.asarray(phi, dtype=float))
    D, half_l = vehicle.wheelbase_m, vehicle.rear_track_m / 2.0
    phi_left = np.arctan(D * kappa / (1.0 - kappa * half_l))
    phi_right = np.arctan(D * kappa / (1.0 + kappa * half_l))
    return phi_left, phi_right

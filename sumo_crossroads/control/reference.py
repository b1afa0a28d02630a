"""The virtual reference vehicle on a Path, indexed by progress s (arc length), not by time."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ControlError


@dataclass(frozen=True)
class Reference:
    """A dense uniform sampling of the path (built once) with the chosen model's reference.

    Arrays over s = 0, ds, ..., length: path pose (x, y, psi unwrapped), kappa, and the reference
    state theta_ref = psi - slip(phi_ref) with phi_ref the model's steering under which the
    guiding point follows the path exactly (`path_steering`: under Eq. 8 a lag behind the
    curvature forward, a lead reversing), so that the reference is a trajectory of the model.
    Lookups interpolate linearly and clamp s to [0, length].

    `following_rear_axle` builds the other kind: the path is the rear axle's (a multi-point turn's
    pieces, whose cusps are where the rear axle stops and the wheels turn at a standstill) and the
    reference is the model's guiding point `axle_offset_m` ahead of it along the heading; `path_s`
    is then the path's arc length at each sample (s stays the guiding point's own).
    """

    model_name: str
    ds: float
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    phi_ref: np.ndarray
    theta_ref: np.ndarray
    axle_offset_m: float = 0.0  # the guiding point this far ahead of the point that follows the path
    path_s: np.ndarray | None = None  # the path's arc length at each sample (None: s itself)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def path_point(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """The point of a vehicle at guiding point (x, y), heading theta, that follows the path."""
        a = self.axle_offset_m
        return (x - a * math.cos(theta), y - a * math.sin(theta)) if a else (x, y)

    def to_path_s(self, s: float) -> float:
        """The path's arc length at progress s (beyond either end: the same distance on)."""
        ps = self.path_s
        if ps is None:
            return s
        if s <= 0.0:
            return s
        if s >= self.s[-1]:
            return float(ps[-1]) + s - float(self.s[-1])
        p = s / self.ds
        i = min(int(p), ps.size - 2)
        return float(ps[i] + (p - i) * (ps[i + 1] - ps[i]))

    def from_path_s(self, path_s):
        """Progress s at the path's arc length path_s, a float or an array (the inverse of
        `to_path_s`; beyond either end the same distance on)."""
        ps = self.path_s
        if ps is None:
            return path_s
        if np.ndim(path_s) == 0:
            if path_s <= 0.0:
                return path_s
            if path_s >= ps[-1]:
                return float(self.s[-1]) + path_s - float(ps[-1])
            return float(np.interp(path_s, ps, self.s))
        path_s = np.asarray(path_s, dtype=float)
        s = np.interp(path_s, ps, self.s)
        s = np.where(path_s <= 0.0, path_s, s)
        return np.where(path_s >= ps[-1], self.s[-1] + path_s - ps[-1], s)

    def at_path_s(self, path_s):
        """`at` the progress where the path's arc length is path_s."""
        return self.at(self.from_path_s(path_s))

    @classmethod
    def following_rear_axle(cls, path, model, ds: float = 0.05, gear: int = 1) -> "Reference":
        """The reference of a vehicle whose rear axle follows `path` (a piece given in its direction
        of travel, as in a GearedPath; gear -1 driven in reverse): its yaw is the path's heading
        (plus pi reversing), its guiding point a = `guiding_point_ahead_of_rear_axle_m()` ahead of the
        rear axle, sampled every ~ds m of that point's own arc length (d s / d path_s =
        sqrt(1 + (a kappa)^2)). The steering is the steady one of the yaw rate, exact here (no lag:
        the yaw is tied to the path): phi_ref = steering(gear kappa_g), kappa_g = kappa / sqrt(1 +
        (a kappa)^2) the yaw per metre of the guiding point. For a = 0 (the bicycle) this is
        `from_path`."""
        a = float(model.guiding_point_ahead_of_rear_axle_m())
        if a == 0.0:
            return cls.from_path(path, model, ds, gear)
        if not (ds > 0):
            raise ValueError(f"reference spacing ds must be > 0, got {ds!r}")
        if gear not in (1, -1):
            raise ValueError(f"gear must be +1 or -1, got {gear!r}")
        length = float(path.length)
        fine = np.linspace(0.0, length, max(2, int(np.ceil(4.0 * length / ds)) + 1))
        kappa_f = path.evaluate(fine)[3]
        rate = np.hypot(1.0, a * kappa_f)  # guiding point's metres per metre of path
        s_of_fine = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(fine))))
        n = max(2, int(np.ceil(s_of_fine[-1] / ds)) + 1)
        s = np.linspace(0.0, float(s_of_fine[-1]), n)
        path_s = np.interp(s, s_of_fine, fine)
        path_s[-1] = length
        x, y, heading, kappa = path.evaluate(path_s)
        theta = heading + (np.pi if gear < 0 else 0.0)  # the vehicle's yaw
        kappa_g = kappa / np.hypot(1.0, a * kappa)
        with np.errstate(invalid="ignore"):
            phi_ref = np.asarray(model.steering(gear * kappa_g), dtype=float)
        if not np.all(np.isfinite(phi_ref)):
            raise ControlError(f"the path's curvature (max |kappa| {np.max(np.abs(kappa)):.4g}) has no "
                               f"steering angle in the {model.name} model")
        theta = np.unwrap(theta)
        return cls(model.name, float(s[1] - s[0]), s, x + a * np.cos(theta), y + a * np.sin(theta),
                   theta + model.slip(phi_ref), kappa_g, phi_ref, theta, a, path_s)

    @classmethod
    def from_samples(cls, model, s, x, y, psi, kappa, gear: int = 1) -> "Reference":
        """From a path sampled at uniformly spaced s starting at 0 (psi may wrap; it is unwrapped).
        psi is the vehicle's heading and kappa = d psi / ds along the driven arc length; `gear` -1
        for a piece driven in reverse, where the model's steering for kappa is that of -kappa
        (theta' = kappa |v| with v < 0); phi_ref from the model's `path_steering`."""
        if gear not in (1, -1):
            raise ValueError(f"gear must be +1 or -1, got {gear!r}")
        s = np.asarray(s, dtype=float)
        if s.ndim != 1 or s.size < 2 or s[0] != 0.0:
            raise ControlError("reference samples need at least two points starting at s = 0")
        ds = (s[-1] - s[0]) / (s.size - 1)
        if not (ds > 0) or not np.allclose(np.diff(s), ds, rtol=1e-9, atol=1e-12):
            raise ControlError("reference samples must be uniformly spaced in s")
        kappa = np.asarray(kappa, dtype=float)
        with np.errstate(invalid="ignore"):
            steady = np.asarray(model.steering(gear * kappa), dtype=float)
        if not np.all(np.isfinite(steady)):
            raise ControlError(f"the path's curvature (max |kappa| {np.max(np.abs(kappa)):.4g}) has no "
                               f"steering angle in the {model.name} model")
        phi_ref = np.asarray(model.path_steering(kappa, ds, gear), dtype=float)
        psi = np.unwrap(np.asarray(psi, dtype=float))
        return cls(model.name, float(ds), s, np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                   psi, kappa, phi_ref, psi - model.slip(phi_ref))

    @classmethod
    def from_path(cls, path, model, ds: float = 0.05, gear: int = 1) -> "Reference":
        """Sample `path` (a geometry Path) every ~ds metres (uniform, ending exactly at its end).
        With gear -1 the path is a reverse piece given in its direction of travel (as in a
        GearedPath): the vehicle's heading is the path's plus pi."""
        if not (ds > 0):
            raise ValueError(f"reference spacing ds must be > 0, got {ds!r}")
        length = float(path.length)
        n = max(2, int(np.ceil(length / ds)) + 1)
        s = np.linspace(0.0, length, n)
        x, y, psi, kappa = path.evaluate(s)
        if gear == -1:
            psi = psi + np.pi
        return cls.from_samples(model, s, x, y, psi, kappa, gear)

    def at(self, s):
        """(x_ref, y_ref, theta_ref, phi_ref, kappa_ref, psi) at progress s (array or scalar)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return tuple(np.interp(s, self.s, a) for a in
                     (self.x, self.y, self.theta_ref, self.phi_ref, self.kappa, self.psi))

"""The virtual reference vehicle on a Path, indexed by progress s (arc length), not by time."""

from __future__ import annotations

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

    @property
    def length(self) -> float:
        return float(self.s[-1])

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

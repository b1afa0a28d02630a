"""Clothoid trigonometry (Wilde 2009) and the half-turn solver (paper-notes section 4, Eqs. 3-5).

cosc(delta) = int_0^1 cos(delta (1 - u^2)) du, sinc(delta) = -int_0^1 sin(delta (1 - u^2)) du: a
clothoid of length L and deflection delta from zero curvature starts at -L (cosc, sinc) in the
frame of its end point and end tangent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import fresnel

from ..errors import GeometryError

_SERIES_LIMIT = 0.5  # |delta| below this: Taylor series (the closed forms divide by eta and delta)
_SERIES_TERMS = 21


def _series_coefficients() -> np.ndarray:
    # g(delta) = int_0^1 exp(i delta (1 - u^2)) du = sum_m (i delta)^m c_m / m!,
    # c_m = int_0^1 (1 - u^2)^m du = 4^m (m!)^2 / (2m + 1)!
    c = [math.factorial(m) ** 2 * 4**m / math.factorial(2 * m + 1) / math.factorial(m) for m in range(_SERIES_TERMS)]
    return np.array(c)


_C = _series_coefficients()
# cosc = sum_n (-1)^n _C[2n] d^(2n); sinc = -sum_n (-1)^n _C[2n+1] d^(2n+1)
_COSC_POLY = np.array([(-1) ** (m // 2) * _C[m] if m % 2 == 0 else 0.0 for m in range(_SERIES_TERMS)])
_SINC_POLY = np.array([-((-1) ** (m // 2)) * _C[m] if m % 2 == 1 else 0.0 for m in range(_SERIES_TERMS)])
_DCOSC_POLY = np.array([(m + 1) * _COSC_POLY[m + 1] for m in range(_SERIES_TERMS - 1)])
_DSINC_POLY = np.array([(m + 1) * _SINC_POLY[m + 1] for m in range(_SERIES_TERMS - 1)])
_COSC_EVEN = _COSC_POLY[::2].tolist()[::-1]  # Horner in delta^2, highest power first
_SINC_ODD = _SINC_POLY[1::2].tolist()[::-1]


def _closed_form(delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cosc, sinc from the Fresnel integrals (paper-notes Eq. for cosc/sinc), any sign of delta."""
    a = np.abs(delta)
    eta = np.sqrt(2.0 * a / np.pi)
    s_eta, c_eta = fresnel(eta)
    ca, sa = np.cos(a), np.sin(a)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosc_ = (ca * c_eta + sa * s_eta) / eta
        sinc_ = np.sign(delta) * (-sa * c_eta + ca * s_eta) / eta
    return cosc_, sinc_


def _by_regime(delta, poly, closed):
    d = np.asarray(delta, dtype=float)
    small = np.abs(d) < _SERIES_LIMIT
    out = np.where(small, np.polynomial.polynomial.polyval(np.where(small, d, 0.0), poly), closed(np.where(small, 1.0, d)))
    return out[()] if out.ndim == 0 else out


def cosc(delta):
    """Wilde's cosc(delta) = int_0^1 cos(delta (1 - u^2)) du, vectorised; even, cosc(0) = 1."""
    return _by_regime(delta, _COSC_POLY, lambda d: _closed_form(d)[0])


def sinc(delta):
    """Wilde's sinc(delta) = -int_0^1 sin(delta (1 - u^2)) du, vectorised; odd, negative for delta > 0."""
    return _by_regime(delta, _SINC_POLY, lambda d: _closed_form(d)[1])


def dcosc(delta):
    """d cosc / d delta = sinc + (1 - cosc) / (2 delta)."""

    def closed(d):
        c, s = _closed_form(d)
        return s + (1.0 - c) / (2.0 * d)

    return _by_regime(delta, _DCOSC_POLY, closed)


def dsinc(delta):
    """d sinc / d delta = -cosc - sinc / (2 delta)."""

    def closed(d):
        c, s = _closed_form(d)
        return -c - s / (2.0 * d)

    return _by_regime(delta, _DSINC_POLY, closed)


def _cosc_sinc_scalar(d: float) -> tuple[float, float]:
    """cosc(d), sinc(d) for one float, without numpy array overhead (the solver's inner loop)."""
    if abs(d) < _SERIES_LIMIT:
        d2 = d * d
        c = s = 0.0
        for a in _COSC_EVEN:
            c = c * d2 + a
        for a in _SINC_ODD:
            s = s * d2 + a
        return c, s * d
    a = abs(d)
    eta = math.sqrt(2.0 * a / math.pi)
    s_eta, c_eta = (float(v) for v in fresnel(eta))
    ca, sa = math.cos(a), math.sin(a)
    return (ca * c_eta + sa * s_eta) / eta, math.copysign(1.0, d) * (-sa * c_eta + ca * s_eta) / eta


@dataclass(frozen=True)
class HalfTurn:
    """One half of a symmetric turn: a clothoid from curvature 0 to kappa_peak (deflection delta_c),
    then an arc of curvature kappa_peak and deflection alpha (absent when alpha == 0).
    Ends at the turn's symmetry point, heading delta; all values for a left (positive) half-turn."""

    delta: float
    xc: float
    kappa_max: float
    alpha: float
    delta_c: float
    sigma: float
    kappa_peak: float
    clothoid_length: float
    arc_length: float

    @property
    def length(self) -> float:
        return self.clothoid_length + self.arc_length


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and value > 0):
            raise GeometryError(f"{name} must be a finite number > 0, got {value!r}")


def _f_alpha(alpha: float, delta: float, xc_kappa: float) -> tuple[float, float]:
    """f(alpha) and f'(alpha) of paper-notes section 4 (the corrected Eq. 5)."""
    c, s = _cosc_sinc_scalar(delta - alpha)
    bracket = c * math.cos(alpha) + s * math.sin(alpha)
    return 2.0 * (delta - alpha) * bracket + math.sin(alpha) - xc_kappa, -bracket


def solve_half_turn(delta: float, xc: float, kappa_max: float) -> HalfTurn:
    """The half-turn of deflection delta (0 < delta < pi/2) whose chord projects to xc on the
    symmetry tangent, with curvature at most kappa_max: a clothoid alone (Eq. 3), or a clothoid to
    kappa_max plus an arc (Eq. 5, Newton on f(alpha) with a bisection fallback)."""
    _check_positive(delta=delta, xc=xc, kappa_max=kappa_max)
    delta, xc, kappa_max = float(delta), float(xc), float(kappa_max)
    if delta >= math.pi / 2:
        raise GeometryError(f"half-turn deflection delta = {delta!r} rad must be below pi/2 (turns below pi)")
    limit = math.sin(delta) / kappa_max
    if xc <= limit:
        raise GeometryError(
            f"infeasible half-turn: xc = {xc!r} m must exceed sin(delta)/kappa_max = {limit!r} m "
            f"(delta = {delta!r} rad, kappa_max = {kappa_max!r} 1/m)"
        )
    c, _ = _cosc_sinc_scalar(delta)
    length = xc / c  # Eq. 3: L = xc / cosc(delta)
    kappa = 2.0 * delta / length
    if kappa <= kappa_max:
        return HalfTurn(delta, xc, kappa_max, 0.0, delta, kappa / length, kappa, length, 0.0)
    xc_kappa = xc * kappa_max
    lo, hi, alpha = 0.0, delta, 0.0  # f(0) > 0 > f(delta); f strictly decreasing on [0, delta]
    for _ in range(100):
        f, df = _f_alpha(alpha, delta, xc_kappa)
        if f == 0.0:
            break
        if f > 0.0:
            lo = alpha
        else:
            hi = alpha
        step = alpha - f / df if df < 0.0 else math.nan
        if not (lo < step < hi):
            step = 0.5 * (lo + hi)
        if abs(step - alpha) <= 4e-16 * max(delta, 1e-300):
            alpha = step
            break
        alpha = step
    delta_c = delta - alpha
    if not delta_c > 0.0:
        raise GeometryError(
            f"infeasible half-turn: xc = {xc!r} m is too close to sin(delta)/kappa_max = {limit!r} m "
            "(the turn would be a pure arc with infinitely sharp clothoids)"
        )
    return HalfTurn(
        delta=delta,
        xc=xc,
        kappa_max=kappa_max,
        alpha=alpha,
        delta_c=delta_c,
        sigma=kappa_max**2 / (2.0 * delta_c),
        kappa_peak=kappa_max,
        clothoid_length=2.0 * delta_c / kappa_max,
        arc_length=alpha / kappa_max,
    )


def min_xc(delta: float, kappa_max: float, max_sharpness: float) -> float:
    """The smallest xc of a half-turn of deflection delta (0 < delta < pi/2) whose clothoid's
    sharpness is at most max_sharpness (1/m^2) with curvature at most kappa_max: the half-turn's
    sharpness falls as xc grows, and at the bound it is either a clothoid alone of length
    sqrt(2 delta / sigma) (when its peak sqrt(2 delta sigma) <= kappa_max: Eq. 3) or a clothoid
    0 -> kappa_max of deflection delta_c = kappa_max^2 / (2 sigma) plus an arc (f(alpha) = 0 of
    paper-notes section 4 solved for xc)."""
    _check_positive(delta=delta, kappa_max=kappa_max, max_sharpness=max_sharpness)
    if delta >= math.pi / 2:
        raise GeometryError(f"half-turn deflection delta = {delta!r} rad must be below pi/2 (turns below pi)")
    sigma = float(max_sharpness)
    if 2.0 * delta * sigma <= kappa_max * kappa_max:
        c, _ = _cosc_sinc_scalar(delta)
        return math.sqrt(2.0 * delta / sigma) * c
    delta_c = kappa_max * kappa_max / (2.0 * sigma)
    alpha = delta - delta_c
    c, s = _cosc_sinc_scalar(delta_c)
    return (2.0 * delta_c * (c * math.cos(alpha) + s * math.sin(alpha)) + math.sin(alpha)) / kappa_max


def check_sharpness(half: HalfTurn, max_sharpness: float | None, what: str) -> None:
    """GeometryError (with the numbers) when the half-turn's clothoid is sharper than max_sharpness."""
    if max_sharpness is not None and half.sigma > max_sharpness * (1.0 + 1e-9):
        need = min_xc(half.delta, half.kappa_max, max_sharpness)
        raise GeometryError(
            f"{what}: clothoid sharpness {half.sigma:.4g} 1/m^2 exceeds max_sharpness = {max_sharpness:g} 1/m^2 "
            f"(xc = {half.xc:.3f} m, needs xc >= {need:.3f} m for a half-turn of {half.delta:.4f} rad "
            f"with kappa_max = {half.kappa_max:g} 1/m)"
        )

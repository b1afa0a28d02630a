"""Poses, path primitives (line, clothoid, arc) in closed form, and `Path`, a G1 chain of them.

Every primitive is a curve of curvature kappa(u) = kappa0 + sigma u for 0 <= u <= length. Its
displacement from its start pose is I(u) = int_0^u exp(i (kappa0 t + sigma t^2 / 2)) dt, evaluated
in closed form: (u, 0) for a line, the circle for an arc, and for a clothoid the Faddeeva form of the
Fresnel integral of shifted argument (stable for long gentle clothoids, where plain Fresnel
differences cancel), or a short exact series when the whole clothoid turns less than 0.1 rad with
negligible sharpness.
"""

from __future__ import annotations

import bisect
import cmath
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.special import wofz

from ..errors import GeometryError

_TWO_PI = 2.0 * math.pi
_SQRT_PI = math.sqrt(math.pi)
_JOIN_TOL = 1e-9  # position (m) and heading (rad) tolerance when concatenating paths
_SERIES_PHASE = 0.1  # a clothoid turning less than this (|kappa0| L + |sigma| L^2 / 2) uses the series
_SERIES_TERMS = 24  # the sigma term alone contributes (sigma L^2 / 2)^(m/2) / (m/2)!: < 1e-17 at m = 22
_SMALL = 24  # evaluate arrays up to this size point by point
_KIND_LINE, _KIND_ARC, _KIND_FADDEEVA, _KIND_SERIES = 0, 1, 2, 3


@dataclass(frozen=True)
class Pose:
    """A planar pose: position (m) and heading theta (rad, counter-clockwise from +x)."""

    x: float
    y: float
    theta: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)):
                raise GeometryError(f"Pose.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))


def _finite(owner: str, name: str, value) -> float:
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)):
        raise GeometryError(f"{owner}.{name} must be a finite number, got {value!r}")
    return float(value)


def _positive_length(owner: str, value) -> float:
    length = _finite(owner, "length", value)
    if length <= 0.0:
        raise GeometryError(f"{owner}.length must be > 0 m, got {value!r}")
    return length


@dataclass(frozen=True)
class Line:
    """A straight segment of `length` m."""

    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive_length("Line", self.length))

    kappa_start = property(lambda self: 0.0)
    kappa_end = property(lambda self: 0.0)
    sigma = property(lambda self: 0.0)


@dataclass(frozen=True)
class Arc:
    """A circular arc of `length` m and constant curvature `kappa` (1/m, positive turns left)."""

    length: float
    kappa: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive_length("Arc", self.length))
        object.__setattr__(self, "kappa", _finite("Arc", "kappa", self.kappa))

    kappa_start = property(lambda self: self.kappa)
    kappa_end = property(lambda self: self.kappa)
    sigma = property(lambda self: 0.0)


@dataclass(frozen=True)
class Clothoid:
    """A clothoid of `length` m whose curvature goes linearly from kappa0 to kappa1 (1/m)."""

    length: float
    kappa0: float
    kappa1: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive_length("Clothoid", self.length))
        object.__setattr__(self, "kappa0", _finite("Clothoid", "kappa0", self.kappa0))
        object.__setattr__(self, "kappa1", _finite("Clothoid", "kappa1", self.kappa1))

    kappa_start = property(lambda self: self.kappa0)
    kappa_end = property(lambda self: self.kappa1)

    @property
    def sigma(self) -> float:
        """Sharpness d kappa / d s (1/m^2)."""
        return (self.kappa1 - self.kappa0) / self.length


Primitive = Line | Arc | Clothoid


class _Kernel:
    """Per-primitive constants of the closed forms, as lists (one-point path) and, built on first
    use, arrays (vectorised path), indexed like the primitives."""

    def __init__(self, kappa0: list, sigma: list, length: list):
        kind, sqa, pref, u0, b0, h0, cross, series = [], [], [], [], [], [], [], []
        for k, sig, n in zip(kappa0, sigma, length):
            phase = abs(k) * n + 0.5 * abs(sig) * n * n
            if sig == 0.0 and k == 0.0:
                kind.append(_KIND_LINE)
            elif phase < _SERIES_PHASE:  # also arcs of tiny curvature, where sin(kappa u) / kappa fails
                kind.append(_KIND_SERIES)
            else:
                kind.append(_KIND_ARC if sig == 0.0 else _KIND_FADDEEVA)
            series.append(_series_coefficients(k, sig) if kind[-1] == _KIND_SERIES else None)
            if kind[-1] != _KIND_FADDEEVA:
                sqa.append(0j), pref.append(0j), u0.append(0.0), b0.append(1.0), h0.append(0j), cross.append(0j)
                continue
            r = cmath.sqrt(-0.5j * sig)  # sqrt(a), a = -i sigma / 2
            p = _SQRT_PI / (2.0 * r)
            v0 = k / sig  # distance from the inflection point
            b = 1.0 if v0 >= 0.0 else -1.0  # branch of sqrt(a) putting the Faddeeva argument in Im z >= 0
            sqa.append(r), pref.append(p), u0.append(v0), b0.append(b)
            h0.append(-b * p * complex(wofz(1j * r * b * v0)))
            # switching branch at the inflection point adds a constant: -2 P exp(i theta_inflection);
            # used only when a point lies past the inflection point, where |theta_inflection| is small
            theta_inflection = -0.5 * sig * v0 * v0
            cross.append(-2.0 * p * cmath.exp(1j * theta_inflection) if abs(theta_inflection) < 1e12 else 0j)
        self._lists = (kind, kappa0, sigma, sqa, pref, u0, b0, h0, cross, series)
        self._arrays = False

    def _build_arrays(self) -> None:
        kind, kappa0, sigma, sqa, pref, u0, b0, h0, cross, series = self._lists
        self.series = np.array([c if c is not None else [0j] * _SERIES_TERMS for c in series], complex)
        self.kind, self.kappa0, self.sigma = np.array(kind), np.array(kappa0, float), np.array(sigma, float)
        self.sqa, self.pref, self.h0, self.cross = (np.array(v, complex) for v in (sqa, pref, h0, cross))
        self.u0, self.b0 = np.array(u0), np.array(b0)
        self._arrays = True

    def displacement(self, j: np.ndarray, u: np.ndarray) -> np.ndarray:
        """I(u) (complex, start frame) for primitive indices j at local arc lengths u."""
        if not self._arrays:
            self._build_arrays()
        out = np.empty(u.shape, complex)
        kind = self.kind[j]
        m = kind == _KIND_LINE
        if m.any():
            out[m] = u[m]
        m = kind == _KIND_ARC
        if m.any():
            k, phi = self.kappa0[j[m]], self.kappa0[j[m]] * u[m]
            out[m] = (np.sin(phi) + 2j * np.sin(0.5 * phi) ** 2) / k
        m = kind == _KIND_FADDEEVA
        if m.any():
            jm, um = j[m], u[m]
            out[m] = self._faddeeva(jm, um)
        m = kind == _KIND_SERIES
        if m.any():
            jm, um = j[m], u[m]
            coef = self.series[jm]
            acc = np.zeros(um.shape, complex)
            for i in range(_SERIES_TERMS - 1, -1, -1):
                acc = acc * um + coef[:, i]
            out[m] = acc * um
        return out

    def _faddeeva(self, j, u):
        sig, sqa, pref, b0 = self.sigma[j], self.sqa[j], self.pref[j], self.b0[j]
        v1 = self.u0[j] + u
        b1 = np.where(v1 > 0.0, 1.0, np.where(v1 < 0.0, -1.0, b0))
        theta = u * (self.kappa0[j] + 0.5 * sig * u)
        h1 = -b1 * pref * np.exp(1j * theta) * wofz(1j * sqa * b1 * v1)
        return h1 - self.h0[j] - 0.5 * (b1 - b0) * self.cross[j]

    def displacement1(self, j: int, u: float) -> complex:
        """I(u) for one primitive and one float (no array overhead)."""
        kind, kappa0, sigma, sqa, pref, u0, b0, h0, cross, series = self._lists
        if kind[j] == _KIND_LINE:
            return complex(u)
        k = kappa0[j]
        if kind[j] == _KIND_ARC:
            phi = k * u
            return complex(math.sin(phi), 2.0 * math.sin(0.5 * phi) ** 2) / k
        sig = sigma[j]
        if kind[j] == _KIND_SERIES:
            acc = 0j
            for c in reversed(series[j]):
                acc = acc * u + c
            return acc * u
        v1 = u0[j] + u
        b1 = 1.0 if v1 > 0.0 else (-1.0 if v1 < 0.0 else b0[j])
        h1 = -b1 * pref[j] * cmath.exp(1j * (u * (k + 0.5 * sig * u))) * complex(wofz(1j * sqa[j] * b1 * v1))
        return h1 - h0[j] - 0.5 * (b1 - b0[j]) * cross[j]


def _series_coefficients(kappa0: float, sigma: float) -> list:
    """b_m with I(u) = sum_m b_m u^(m+1): exp(i phi(t)) = sum_m a_m t^m where phi' = kappa0 + sigma t,
    so (m + 1) a_(m+1) = i (kappa0 a_m + sigma a_(m-1)); b_m = a_m / (m + 1)."""
    a = [1.0 + 0j, 1j * kappa0]
    for m in range(1, _SERIES_TERMS - 1):
        a.append(1j * (kappa0 * a[m] + sigma * a[m - 1]) / (m + 1))
    return [a_m / (m + 1) for m, a_m in enumerate(a)]


class Path:
    """A continuous (G1; G2 where the primitives' curvatures match) chain of primitives from `start`.

    Arc length s runs from 0 to `length`; outside that range the path continues along the straight
    tangent lines of its start and end (curvature 0), so evaluation and projection never fail.
    Immutable: build a new Path to change it.
    """

    __slots__ = ("_start", "_primitives", "_length", "_kernel", "_end", "_dense", "_dense_lists", "_scalar",
                 "_arr")

    def __init__(self, start: Pose, primitives: Sequence[Primitive]):
        if not isinstance(start, Pose):
            raise GeometryError(f"Path start must be a Pose, got {start!r}")
        prims = tuple(primitives)
        if not prims:
            raise GeometryError("a Path needs at least one primitive")
        for p in prims:
            if not isinstance(p, (Line, Arc, Clothoid)):
                raise GeometryError(f"not a path primitive: {p!r}")
        self._start, self._primitives = start, prims
        lengths = [p.length for p in prims]
        kappa0 = [p.kappa_start for p in prims]
        sigma = [p.sigma for p in prims]
        # index 0 and n + 1: the tangent lines before the start and after the end
        kernel = _Kernel([0.0] + kappa0 + [0.0], [0.0] + sigma + [0.0], [1.0] + lengths + [1.0])
        n = len(prims)
        x, y, t = start.x, start.y, start.theta
        s0, x0, y0, t0 = [0.0, 0.0], [x], [y], [t]
        for i in range(n):
            x0.append(x), y0.append(y), t0.append(t)
            d = kernel.displacement1(i + 1, lengths[i]) * cmath.exp(1j * t)
            x, y = x + d.real, y + d.imag
            t = t + lengths[i] * (kappa0[i] + 0.5 * sigma[i] * lengths[i])
            s0.append(s0[-1] + lengths[i])
        x0.append(x), y0.append(y), t0.append(t)
        self._length = s0[-1]
        self._kernel = kernel
        self._end = Pose(x, y, t)
        self._dense = None
        self._arr = None
        # one-point fast path: plain floats. At a primitive's end s (only the path's end, s = length)
        # its exact length and kappa_end are used: s - s0 would leave kappa off by sigma * ulp(s)
        self._scalar = (s0[1:-1], s0, x0, y0, t0, [math.cos(v) for v in t0], [math.sin(v) for v in t0],
                        [0.0] + kappa0 + [0.0], [0.0] + sigma + [0.0], [math.inf] + lengths + [math.inf],
                        [0.0] + [p.kappa_end for p in prims] + [0.0], [math.inf] + s0[2:] + [math.inf])

    def _arrays(self):
        if self._arr is None:
            self._arr = tuple(np.array(v) for v in self._scalar)
        return self._arr

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def line(cls, pose: Pose, length: float) -> "Path":
        """A straight path of `length` m from `pose`."""
        return cls(pose, [Line(length)])

    def concat(self, other: "Path") -> "Path":
        """This path followed by `other`, which must start at this path's end pose."""
        if not isinstance(other, Path):
            raise GeometryError(f"can only concatenate a Path, got {type(other).__name__}")
        a, b = self._end, other._start
        gap = math.hypot(b.x - a.x, b.y - a.y)
        turn = abs(math.remainder(b.theta - a.theta, _TWO_PI))
        if gap > _JOIN_TOL or turn > _JOIN_TOL:
            raise GeometryError(
                f"paths do not join: the second starts {gap:.3g} m and {turn:.3g} rad from the first's end "
                f"(end {a}, start {b}; tolerance {_JOIN_TOL} m and rad)"
            )
        return Path(self._start, self._primitives + other._primitives)

    __add__ = concat

    # ---- properties ---------------------------------------------------------------------------
    @property
    def length(self) -> float:
        return self._length

    @property
    def start_pose(self) -> Pose:
        return self._start

    @property
    def end_pose(self) -> Pose:
        return self._end

    @property
    def primitives(self) -> tuple:
        return self._primitives

    @property
    def breakpoints(self) -> np.ndarray:
        """Arc lengths of the joints: 0, the start of each following primitive, and `length`."""
        return np.array(self._scalar[1][1:])

    def __repr__(self) -> str:
        return f"Path(start={self._start}, primitives={list(self._primitives)})"

    # ---- evaluation ---------------------------------------------------------------------------
    def evaluate(self, s):
        """(x, y, theta, kappa) at arc length(s) s: arrays of s's shape, or floats for a scalar s."""
        if isinstance(s, float) or np.ndim(s) == 0:
            s = float(s)
            if not math.isfinite(s):
                raise GeometryError(f"arc length s must be finite, got {s!r}")
            return self._evaluate1(s)
        s = np.asarray(s, dtype=float)
        flat = s.ravel()
        if not np.isfinite(flat).all():
            raise GeometryError("arc lengths s must be finite")
        if flat.size <= _SMALL:  # numpy's per-call overhead dominates: one point at a time
            rows = [self._evaluate1(v) for v in flat.tolist()]
            return tuple(np.array(c).reshape(s.shape) for c in zip(*rows))
        bp, s0, x0, y0, t0, c0, sn0, kappa0, sigma, len_ext, k1_ext, send_ext = self._arrays()
        j = np.searchsorted(bp, flat, side="right")
        j[flat > self._length] = len(self._primitives) + 1
        at_end = flat >= send_ext[j]
        u = np.where(at_end, len_ext[j], flat - s0[j])
        d = self._kernel.displacement(j, u)
        c, sn = c0[j], sn0[j]
        x = x0[j] + c * d.real - sn * d.imag
        y = y0[j] + sn * d.real + c * d.imag
        k0, sig = kappa0[j], sigma[j]
        theta = t0[j] + u * (k0 + 0.5 * sig * u)  # heading: integral of kappa0 + sigma u
        kappa = np.where(at_end, k1_ext[j], k0 + sig * u)
        return tuple(a.reshape(s.shape) for a in (x, y, theta, kappa))

    def _evaluate1(self, s: float) -> tuple[float, float, float, float]:
        bp, s0, x0, y0, t0, c0, sn0, kappa0, sigma, len_ext, k1_ext, send_ext = self._scalar
        j = len(self._primitives) + 1 if s > self._length else bisect.bisect_right(bp, s)
        at_end = s >= send_ext[j]
        u = len_ext[j] if at_end else s - s0[j]
        d = self._kernel.displacement1(j, u)
        c, sn, k0, sig = c0[j], sn0[j], kappa0[j], sigma[j]
        return (x0[j] + c * d.real - sn * d.imag, y0[j] + sn * d.real + c * d.imag,
                t0[j] + u * (k0 + 0.5 * sig * u), k1_ext[j] if at_end else k0 + sig * u)

    def sample(self, ds: float):
        """Arrays (s, x, y, theta, kappa) at s = 0, ds, 2 ds, ... and at `length` (the last step may be
        shorter than ds)."""
        step = _finite("Path.sample", "ds", ds)
        if step <= 0.0:
            raise GeometryError(f"sample spacing ds must be > 0 m, got {ds!r}")
        n = int(math.floor(self._length / step))
        s = np.arange(n + 1) * step
        if self._length - s[-1] > 1e-9 * max(1.0, self._length):
            s = np.append(s, self._length)
        else:
            s[-1] = self._length
        return (s, *self.evaluate(s))

    # ---- projection ---------------------------------------------------------------------------
    def _dense_samples(self):
        if self._dense is None:
            kappa_abs = max(max(abs(p.kappa_start), abs(p.kappa_end)) for p in self._primitives)
            h = min(0.5, 0.1 / kappa_abs) if kappa_abs > 0 else 0.5
            m = max(1, int(math.ceil(self._length / h)))
            s = np.linspace(0.0, self._length, m + 1)
            x, y, theta, kappa = self.evaluate(s)
            self._dense = (self._length / m, s, x, y, theta, kappa)
            self._dense_lists = (s.tolist(), x.tolist(), y.tolist(), theta.tolist(), kappa.tolist())
        return self._dense

    def project(self, points, s_hint=None):
        """Arc length s and signed lateral offset (left of the direction of travel positive) of the
        nearest point of the path to each point: points of shape (2,) give floats, shape (n, 2) arrays.
        With `s_hint` (a float or one per point) the search is local to s_hint +- 3 m; without it,
        global. Exact: a few Newton steps on the closed form after a dense-sample initial guess."""
        if s_hint is not None and isinstance(s_hint, (float, int)) and len(points) == 2 and np.ndim(points) == 1:
            px, py = points
            return self._project1(float(px), float(py), float(s_hint))
        p = np.asarray(points, dtype=float)
        if p.shape == (2,):
            if s_hint is not None and np.ndim(s_hint) == 0:
                return self._project1(float(p[0]), float(p[1]), float(s_hint))
            s, d = self.project(p.reshape(1, 2), s_hint)
            return float(s[0]), float(d[0])
        if p.ndim != 2 or p.shape[1] != 2:
            raise GeometryError(f"points must have shape (2,) or (n, 2), got {p.shape}")
        if not np.isfinite(p).all():
            raise GeometryError("points must be finite")
        h, ds_, dx, dy, dth, dk = self._dense_samples()
        px, py = p[:, 0], p[:, 1]
        m = ds_.size
        if s_hint is None:
            # start from the nearest few local minima of the sample distance: a path passing near
            # itself (a spiral, a hairpin) has several, and the nearest sample may sit on the wrong one
            k = min(_CANDIDATES, m)
            cand = np.empty((px.size, k), dtype=np.intp)
            chunk = max(1, 2_000_000 // m)
            for a in range(0, px.size, chunk):
                d2 = (px[a:a + chunk, None] - dx[None, :]) ** 2 + (py[a:a + chunk, None] - dy[None, :]) ** 2
                if m > 2:
                    interior = (d2[:, 1:-1] <= d2[:, :-2]) & (d2[:, 1:-1] <= d2[:, 2:])
                    minima = np.concatenate([d2[:, :1] <= d2[:, 1:2], interior, d2[:, -1:] <= d2[:, -2:-1]], axis=1)
                    d2 = np.where(minima, d2, np.inf)
                part = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < m else np.broadcast_to(np.arange(m), d2.shape)
                # non-minima (inf) fall back to the overall nearest sample
                nearest = np.argmin(d2, axis=1)[:, None]
                cand[a:a + chunk] = np.where(np.isfinite(np.take_along_axis(d2, part, axis=1)), part, nearest)
        else:
            hint = np.broadcast_to(np.asarray(s_hint, dtype=float), px.shape)
            w = _WINDOW
            centre = np.clip(np.rint(hint / h).astype(np.intp), 0, m - 1)
            idx = np.clip(centre[:, None] + np.arange(-w, w + 1)[None, :], 0, m - 1)
            d2 = (px[:, None] - dx[idx]) ** 2 + (py[:, None] - dy[idx]) ** 2
            cand = idx[np.arange(px.size), np.argmin(d2, axis=1)][:, None]
        k = cand.shape[1]
        best = cand.ravel()
        qx, qy = np.repeat(px, k), np.repeat(py, k)
        s = ds_[best]
        x, y, th, kap = dx[best], dy[best], dth[best], dk[best]
        for _ in range(_NEWTON_MAX):
            s, step, off = _newton_step(s, x, y, th, kap, qx, qy, h)
            if np.all(np.abs(step) < _NEWTON_TOL):
                break
            x, y, th, kap = self.evaluate(s)
        else:
            x, y, th, kap = self.evaluate(s)
            off = -np.sin(th) * (qx - x) + np.cos(th) * (qy - y)
        if k == 1:
            return s, off
        s, off = s.reshape(-1, k), off.reshape(-1, k)
        x, y = x.reshape(-1, k), y.reshape(-1, k)
        pick = np.argmin((x - px[:, None]) ** 2 + (y - py[:, None]) ** 2, axis=1)[:, None]
        return np.take_along_axis(s, pick, axis=1)[:, 0], np.take_along_axis(off, pick, axis=1)[:, 0]

    def project_point(self, px: float, py: float, s_hint: float) -> tuple[float, float]:
        """`project` of one point (px, py) hinted with s_hint, on floats: (s, lateral offset).
        The per-period call of the closed loop (no array handling)."""
        return self._project1(px, py, s_hint)

    def _project1(self, px: float, py: float, s_hint: float) -> tuple[float, float]:
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(s_hint)):
            raise GeometryError(f"point and s_hint must be finite, got ({px}, {py}), {s_hint}")
        h = self._dense_samples()[0]
        ls, lx, ly, lth, lk = self._dense_lists
        m = len(lx)
        centre = min(max(int(round(s_hint / h)), 0), m - 1)
        first = max(centre - _WINDOW, 0)
        best, i = math.inf, centre
        for n, (qx, qy) in enumerate(zip(lx[first:centre + _WINDOW + 1], ly[first:centre + _WINDOW + 1]), first):
            dx, dy = qx - px, qy - py
            d2 = dx * dx + dy * dy
            if d2 < best:
                best, i = d2, n
        s, x, y, th, k = ls[i], lx[i], ly[i], lth[i], lk[i]
        for _ in range(_NEWTON_MAX):
            c, sn = math.cos(th), math.sin(th)
            ex, ey = px - x, py - y
            along, off = c * ex + sn * ey, -sn * ex + c * ey
            step = along / max(1.0 - k * off, 0.05)
            limit = 2.0 * h + (0.5 / abs(k) if k != 0.0 else math.inf)  # half a radian of arc at most
            step = min(max(step, -limit), limit)
            s += step
            if abs(step) < _NEWTON_TOL:
                return s, off
            x, y, th, k = self._evaluate1(s)
        c, sn = math.cos(th), math.sin(th)
        return s, -sn * (px - x) + c * (py - y)


_CANDIDATES = 4  # starting points of a projection without hint
_WINDOW = 6  # dense samples either side of the hint searched for the initial guess (+- 3 m at most)
_NEWTON_MAX = 12
_NEWTON_TOL = 1e-9  # m; the step after this is below 1e-15 m (quadratic convergence)


def _newton_step(s, x, y, th, k, px, py, h):
    """One Newton step on d/ds |p - P(s)|^2 / 2 = 0; returns (new s, step, offset at the old s)."""
    c, sn = np.cos(th), np.sin(th)
    ex, ey = px - x, py - y
    along, off = c * ex + sn * ey, -sn * ex + c * ey
    with np.errstate(divide="ignore", over="ignore"):
        limit = 2.0 * h + 0.5 / np.abs(k)  # half a radian of arc at most
    step = np.clip(along / np.maximum(1.0 - k * off, 0.05), -limit, limit)
    return s + step, step, off

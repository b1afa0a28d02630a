"""The paper's two maneuvers: a symmetric turn (two half-turns) and a lane change (two opposite turns)."""

from __future__ import annotations

import math

from ..errors import GeometryError
from .clothoid import HalfTurn, _check_positive, check_sharpness, min_xc, solve_half_turn
from .path import Arc, Clothoid, Path, Pose


def _turn_primitives(half: HalfTurn, sign: float) -> list:
    """Clothoid 0 -> kappa, arc (both halves' arcs in one), clothoid kappa -> 0; sign +1 left, -1 right."""
    k = sign * half.kappa_peak
    prims = [Clothoid(half.clothoid_length, 0.0, k)]
    if half.arc_length > 0.0:
        prims.append(Arc(2.0 * half.arc_length, k))
    prims.append(Clothoid(half.clothoid_length, k, 0.0))
    return prims


def turn(pose: Pose, deflection: float, xc: float, kappa_max: float, max_sharpness: float | None = None) -> Path:
    """The symmetric minimal-steering turn from `pose` changing the heading by `deflection` rad
    (positive left, 0 < |deflection| < pi); the turn's chord is 2 xc m long and its curvature at
    most kappa_max. It starts and ends at zero curvature, xc / cos(deflection / 2) m from the corner
    where the entry and exit lines meet. With `max_sharpness` (1/m^2) a turn whose clothoids are
    sharper is refused (GeometryError)."""
    if not isinstance(pose, Pose):
        raise GeometryError(f"turn pose must be a Pose, got {pose!r}")
    if not (isinstance(deflection, (int, float)) and math.isfinite(deflection)) or not 0.0 < abs(deflection) < math.pi:
        raise GeometryError(f"turn deflection must satisfy 0 < |deflection| < pi rad, got {deflection!r}")
    _check_positive(xc=xc, kappa_max=kappa_max)
    delta = 0.5 * abs(deflection)
    limit = math.sin(delta) / kappa_max
    if xc <= limit:
        raise GeometryError(
            f"infeasible turn: deflection {deflection!r} rad with kappa_max = {kappa_max!r} 1/m needs "
            f"xc > sin(|deflection| / 2) / kappa_max = {limit!r} m, got xc = {xc!r} m"
        )
    half = solve_half_turn(delta, xc, kappa_max)
    check_sharpness(half, max_sharpness, f"turn of {deflection:.4f} rad")
    return Path(pose, _turn_primitives(half, math.copysign(1.0, deflection)))


def lane_change(pose: Pose, lateral_offset: float, length: float, kappa_max: float,
                max_sharpness: float | None = None) -> Path:
    """A lane change from `pose`: `lateral_offset` m to the left (negative: right) over `length` m
    along the heading, as two opposite symmetric turns with the same xc = sqrt(length^2 + offset^2)/4,
    each half-turn of deflection atan(|offset| / length). Ends parallel to the start heading.
    A zero offset gives a straight line. With `max_sharpness` (1/m^2) a lane change whose
    clothoids are sharper is refused (GeometryError; see min_lane_change_length)."""
    if not isinstance(pose, Pose):
        raise GeometryError(f"lane change pose must be a Pose, got {pose!r}")
    if not (isinstance(lateral_offset, (int, float)) and math.isfinite(lateral_offset)):
        raise GeometryError(f"lane change lateral_offset must be a finite number, got {lateral_offset!r}")
    _check_positive(length=length, kappa_max=kappa_max)
    if lateral_offset == 0.0:
        return Path.line(pose, length)
    w = abs(lateral_offset)
    needed = 4.0 * w / (length**2 + w**2)  # xc > sin(delta) / kappa_max with tan(delta) = w / length
    if kappa_max <= needed:
        raise GeometryError(
            f"infeasible lane change: offset {lateral_offset!r} m over {length!r} m needs "
            f"kappa_max > 4 |offset| / (length^2 + offset^2) = {needed!r} 1/m, got {kappa_max!r}"
        )
    half = solve_half_turn(math.atan2(w, length), math.hypot(length, w) / 4.0, kappa_max)
    check_sharpness(half, max_sharpness, f"lane change of {lateral_offset:.3f} m over {length:.3f} m")
    sign = math.copysign(1.0, lateral_offset)
    return Path(pose, _turn_primitives(half, sign) + _turn_primitives(half, -sign))


def min_lane_change_length(lateral_offset: float, kappa_max: float, max_sharpness: float | None = None) -> float:
    """The shortest longitudinal length of a lane change of `lateral_offset` m within kappa_max
    (4 |w| / (D^2 + w^2) < kappa_max) and, if given, max_sharpness: its half-turns have deflection
    atan(|w| / D) and xc = sqrt(D^2 + w^2) / 4, and xc - min_xc(atan(|w| / D)) grows with D, so
    bisection on D. Slightly above the bound (by 1e-6 relative), so that it is feasible."""
    w = abs(float(lateral_offset))
    _check_positive(kappa_max=kappa_max)
    if w == 0.0:
        return 0.0
    d_kappa = math.sqrt(max(4.0 * w / kappa_max - w * w, 0.0))
    if max_sharpness is None:
        return max(d_kappa * (1.0 + 1e-6), 1e-6)
    room = lambda d: math.hypot(d, w) / 4.0 - min_xc(math.atan2(w, d), kappa_max, max_sharpness)  # noqa: E731
    lo = max(d_kappa, 1e-9)
    if room(lo) >= 0.0:
        return lo * (1.0 + 1e-6)
    hi = max(2.0 * lo, 1.0)
    while room(hi) < 0.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if room(mid) < 0.0 else (lo, mid)
    return hi * (1.0 + 1e-6)


__all__ = ["turn", "lane_change", "min_lane_change_length"]

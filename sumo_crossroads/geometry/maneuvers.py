"""The paper's two maneuvers: a symmetric turn (two half-turns) and a lane change (two opposite turns)."""

from __future__ import annotations

import math

from ..errors import GeometryError
from .clothoid import HalfTurn, _check_positive, solve_half_turn
from .path import Arc, Clothoid, Path, Pose


def _turn_primitives(half: HalfTurn, sign: float) -> list:
    """Clothoid 0 -> kappa, arc (both halves' arcs in one), clothoid kappa -> 0; sign +1 left, -1 right."""
    k = sign * half.kappa_peak
    prims = [Clothoid(half.clothoid_length, 0.0, k)]
    if half.arc_length > 0.0:
        prims.append(Arc(2.0 * half.arc_length, k))
    prims.append(Clothoid(half.clothoid_length, k, 0.0))
    return prims


def turn(pose: Pose, deflection: float, xc: float, kappa_max: float) -> Path:
    """The symmetric minimal-steering turn from `pose` changing the heading by `deflection` rad
    (positive left, 0 < |deflection| < pi); the turn's chord is 2 xc m long and its curvature at
    most kappa_max. It starts and ends at zero curvature, xc / cos(deflection / 2) m from the corner
    where the entry and exit lines meet."""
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
    return Path(pose, _turn_primitives(half, math.copysign(1.0, deflection)))


def lane_change(pose: Pose, lateral_offset: float, length: float, kappa_max: float) -> Path:
    """A lane change from `pose`: `lateral_offset` m to the left (negative: right) over `length` m
    along the heading, as two opposite symmetric turns with the same xc = sqrt(length^2 + offset^2)/4,
    each half-turn of deflection atan(|offset| / length). Ends parallel to the start heading.
    A zero offset gives a straight line."""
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
    sign = math.copysign(1.0, lateral_offset)
    return Path(pose, _turn_primitives(half, sign) + _turn_primitives(half, -sign))


__all__ = ["turn", "lane_change"]

"""Turning around: a forward U-turn, or a three-point turn (forward, reverse, forward), each piece
of the paper's symmetric turns (clothoid, arc, clothoid) and lines, so G2 within each piece.

Both work in the frame of the start pose (x ahead, y to the left): they end heading pi + eps
(eps small: the far lane's direction minus pi) on the line y = lateral. The turns used are
left turns (positive deflection); mirror the frame for a right-hand turnaround. A symmetric turn
of deflection d and xc moves its start 2 xc along the direction start heading + d / 2 (its chord),
which makes the end points closed-form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError
from .clothoid import min_xc
from .gears import GearedPath, vehicle_pose
from .maneuvers import turn
from .path import Line, Path, Pose

_MARGIN = 1.0 + 1e-6  # xc this factor above the kappa_max / sharpness bound
_GRID = 48  # deflections of the first piece tried by the three-point turn


def _xc_min(delta: float, kappa_max: float, max_sharpness: float) -> float:
    return _MARGIN * max(math.sin(delta) / kappa_max * 1.001, min_xc(delta, kappa_max, max_sharpness))


def _e(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _local(pose: Pose, frame: Pose, mirror: bool) -> Pose:
    """`pose` given in the start frame (mirrored in y if `mirror`) -> world."""
    y, th = (-pose.y, -pose.theta) if mirror else (pose.y, pose.theta)
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    return Pose(frame.x + c * pose.x - s * y, frame.y + s * pose.x + c * y, frame.theta + th)


def u_turn_width(eps: float, kappa_max: float, max_sharpness: float) -> float:
    """The least distance (m) between the centre lines that a forward U-turn (see u_turn) needs."""
    d1, d2 = 0.5 * math.pi, 0.5 * math.pi + abs(eps)
    m = max(_xc_min(d1 / 2, kappa_max, max_sharpness), _xc_min(d2 / 2, kappa_max, max_sharpness))
    return m * (2.0 * math.sin(d1 / 2) + 2.0 * math.cos(d2 / 2))


def u_turn(pose: Pose, lateral: float, eps: float, kappa_max: float, max_sharpness: float,
           xc_pref: float) -> Path:
    """A forward U-turn from `pose` onto the antiparallel line `lateral` m to its left (negative:
    right), ending heading pose.theta + pi + eps: a turn of pi/2, a line across, a turn of
    pi/2 + eps (for a left U-turn; mirrored for a right one). xc is xc_pref where it fits.
    GeometryError (with the widths) when the lines are too close for kappa_max and max_sharpness."""
    sign = 1.0 if lateral >= 0 else -1.0
    w, e = abs(lateral), sign * eps
    d1, d2 = 0.5 * math.pi, 0.5 * math.pi + e
    if not 0.0 < d2 < math.pi:
        raise GeometryError(f"U-turn: the far lane's direction is {math.degrees(eps):.1f} degrees off antiparallel")
    m = max(_xc_min(d1 / 2, kappa_max, max_sharpness), _xc_min(d2 / 2, kappa_max, max_sharpness))
    # y_end = 2 xc sin(pi/4) + L + 2 xc sin(pi/2 + d2/2) (chords of the two turns, the line between)
    per_xc = 2.0 * math.sin(d1 / 2) + 2.0 * math.cos(d2 / 2)
    if w < m * per_xc:
        raise GeometryError(
            f"U-turn needs {m * per_xc:.2f} m between the lanes' centre lines for kappa_max = {kappa_max:g} 1/m "
            f"and max_sharpness = {max_sharpness:g} 1/m^2, has {w:.2f} m")
    xc = min(max(xc_pref, m), w / per_xc)
    line = w - xc * per_xc
    start = Pose(0.0, 0.0, 0.0)
    p = turn(start, d1, xc, kappa_max, max_sharpness)
    prims = list(p.primitives)
    if line > 1e-9:
        prims.append(Line(line))
    p = Path(start, prims)
    prims += list(turn(p.end_pose, d2, xc, kappa_max, max_sharpness).primitives)
    local = Path(start, prims)
    if sign < 0:
        local = _mirror(local)
    return Path(_local(local.start_pose, pose, False), local.primitives)


def _mirror(path: Path) -> Path:
    from .path import Arc, Clothoid

    def flip(q):
        if isinstance(q, Line):
            return q
        if isinstance(q, Arc):
            return Arc(q.length, -q.kappa)
        return Clothoid(q.length, -q.kappa0, -q.kappa1)

    s = path.start_pose
    return Path(Pose(s.x, -s.y, -s.theta), [flip(q) for q in path.primitives])


@dataclass(frozen=True)
class _ThreePoint:
    d: float  # deflection of the first and (plus eps) the last forward turn, rad
    xc1: float
    xc2: float
    slack: float  # m of room left in the band / the bounds


def _turn_bounds(d: float, e: float, kappa_max: float, max_sharpness: float):
    """For a first turn of d rad: (d2, d3, m1, m2, a, b): the reverse turn pi - 2 d and the last
    turn d + e, the least xc of the forward turns (m1) and of the reverse one (m2), and the
    lateral rise per unit xc of the first turn (a = 2 sin(d/2)) and of the last (b); None when
    the turns do not exist."""
    d2, d3 = math.pi - 2.0 * d, d + e
    if not (0.0 < d3 < math.pi and d2 > 0.0):
        return None
    m1 = max(_xc_min(d / 2, kappa_max, max_sharpness), _xc_min(d3 / 2, kappa_max, max_sharpness))
    m2 = _xc_min(d2 / 2, kappa_max, max_sharpness)
    return d2, d3, m1, m2, 2.0 * math.sin(d / 2), 2.0 * math.sin((d - e) / 2)


def _three_point_params(w: float, e: float, lo: float, hi: float, kappa_max: float,
                        max_sharpness: float, settle: float) -> _ThreePoint | None:
    """d and the xc's: forward turn d (xc1) and a line of `settle` m, reverse turn pi - 2 d (xc2)
    and a line of `settle` m, forward turn d + e (xc1). With r = 2 xc1 sin(d/2), r' = 2 xc1
    sin((d - e)/2): y after the first piece r + settle sin d <= hi, after the second w - r' >= lo
    (the two lines' rise and drop cancel), and xc2 = (r + r' - w) / 2 above its bound."""
    best = None
    for d in np.linspace(0.12, 0.5 * math.pi - 0.04, _GRID):
        d = float(d)
        bounds = _turn_bounds(d, e, kappa_max, max_sharpness)
        if bounds is None:
            continue
        d2, d3, m1, m2, a, b = bounds
        lower = max(m1, (2.0 * m2 + w) / (a + b))
        upper = min((hi - settle * math.sin(d)) / a, (w - lo) / b)
        if upper <= lower:
            continue
        xc1 = 0.5 * (lower + upper)
        slack = (upper - lower) * min(a, b) / 2.0
        if best is None or slack > best.slack:
            best = _ThreePoint(d, xc1, 0.5 * (xc1 * (a + b) - w), slack)
    return best


SETTLE_M = (1.5, 0.75, 0.0)  # straight line before each cusp, longest that fits: the tracker settles


def three_point_turn(pose: Pose, lateral: float, eps: float, band: tuple[float, float], kappa_max: float,
                     max_sharpness: float, settle_m: tuple[float, ...] = SETTLE_M,
                     like: GearedPath | None = None) -> GearedPath:
    """A three-point turn from `pose` onto the antiparallel line `lateral` m to the left (negative:
    right) with lateral positions within band = (lo, hi) m of the start line (lo < 0 < hi, lateral
    within): forward turn, line, cusp, reverse turn, line, cusp, forward turn, ending heading
    pose.theta + pi + eps; the lines before the cusps the first of `settle_m` that fits.
    `like` (a three-point turn built for a slightly different lateral): keep its deflection,
    first xc and lines, re-solve only the reverse turn's xc (fast; for fitting the end).
    GeometryError with the widths when none fits."""
    sign = 1.0 if lateral >= 0 else -1.0
    w, e = abs(lateral), sign * eps
    lo, hi = (band[0], band[1]) if sign > 0 else (-band[1], -band[0])
    if not lo < 0.0 < hi or not lo < w < hi:
        raise GeometryError(f"three-point turn: the band {band} m must hold both lane lines (0 and {lateral:.2f} m)")
    prm = None
    if like is not None:
        prm, settle = _like(like, w, e)
    for settle in (() if prm is not None else settle_m):
        prm = _three_point_params(w, e, lo, hi, kappa_max, max_sharpness, settle)
        if prm is not None:
            break
    if prm is None:
        raise GeometryError(
            f"three-point turn does not fit between {lo:.2f} m and {hi:.2f} m of the start line "
            f"(target line at {w:.2f} m) with kappa_max = {kappa_max:g} 1/m and max_sharpness = {max_sharpness:g} 1/m^2")
    return _build_three_point(pose, sign, prm, settle, e, kappa_max, max_sharpness)


def three_point_turn_options(lateral: float, eps: float, band: tuple[float, float], kappa_max: float,
                             max_sharpness: float, settle_m: tuple[float, ...] = (0.0, SETTLE_M[1])):
    """The parameters of the three-point turns (as three_point_turn, onto the line `lateral` m to
    the left within `band`) that fit, the most compact along the start heading first: the first
    turn's deflection from pi/2 down, its xc at the least the bounds allow, the lines before the
    cusps shortest first. Each item is an opaque option for `three_point_turn_from`."""
    sign = 1.0 if lateral >= 0 else -1.0
    w, e = abs(lateral), sign * eps
    lo, hi = (band[0], band[1]) if sign > 0 else (-band[1], -band[0])
    if not lo < 0.0 < hi or not lo < w < hi:
        return
    for d in np.linspace(0.5 * math.pi - 0.04, 0.12, _GRID):
        d = float(d)
        bounds = _turn_bounds(d, e, kappa_max, max_sharpness)
        if bounds is None:
            continue
        d2, d3, m1, m2, a, b = bounds
        xc1 = max(m1, (2.0 * m2 + w) / (a + b)) * _MARGIN
        for settle in settle_m:
            if xc1 * a + settle * math.sin(d) > hi or w - xc1 * b < lo:
                continue
            yield (sign, _ThreePoint(d, xc1, 0.5 * (xc1 * (a + b) - w), 0.0), settle, e)


def three_point_turn_from(pose: Pose, option, kappa_max: float, max_sharpness: float) -> GearedPath:
    """The three-point turn from `pose` of an option of `three_point_turn_options`."""
    sign, prm, settle, e = option
    return _build_three_point(pose, sign, prm, settle, e, kappa_max, max_sharpness)


def _build_three_point(pose, sign, prm: _ThreePoint, settle, e, kappa_max, max_sharpness) -> GearedPath:
    d = prm.d
    start = Pose(0.0, 0.0, 0.0)
    p1 = _with_line(turn(start, d, prm.xc1, kappa_max, max_sharpness), settle)
    travel2 = vehicle_pose(p1.end_pose, -1)
    p2 = _with_line(turn(travel2, math.pi - 2.0 * d, prm.xc2, kappa_max, max_sharpness), settle)
    p3 = turn(vehicle_pose(p2.end_pose, -1), d + e, prm.xc1, kappa_max, max_sharpness)
    pieces = [(p1, 1), (p2, -1), (p3, 1)]
    out = []
    for p, g in pieces:
        local = _mirror(p) if sign < 0 else p
        out.append((Path(_local(local.start_pose, pose, False), local.primitives), g))
    return GearedPath(out)


def _like(turn3: GearedPath, w: float, e: float) -> tuple[_ThreePoint, float]:
    """The parameters of three-point turn `turn3` with the reverse turn's xc solved for `w`."""
    first = turn3.pieces[0][0].primitives
    last = first[-1]
    settle = last.length if isinstance(last, Line) else 0.0
    turn_prims = first[:-1] if settle else first
    d = abs(sum(q.length * 0.5 * (q.kappa_start + q.kappa_end) for q in turn_prims))
    p1 = Path(Pose(0.0, 0.0, 0.0), turn_prims).end_pose
    xc1 = math.hypot(p1.x, p1.y) / 2.0  # the chord of a symmetric turn is 2 xc
    a, b = 2.0 * math.sin(d / 2), 2.0 * math.sin((d - e) / 2)
    return _ThreePoint(d, xc1, 0.5 * (xc1 * (a + b) - w), 0.0), settle


def _with_line(path: Path, line: float) -> Path:
    return Path(path.start_pose, list(path.primitives) + [Line(line)]) if line > 0.0 else path


__all__ = ["three_point_turn", "three_point_turn_from", "three_point_turn_options", "u_turn", "u_turn_width"]

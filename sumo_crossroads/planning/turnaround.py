"""Turnarounds (SUMO direction 't'): the last leg of the incoming road and the first leg of the
outgoing (antiparallel) one joined by a forward U-turn where the lanes are far enough apart for
kappa_max and max_sharpness, else by a three-point turn within the width of both roads' lanes.
Where SUMO has a turnaround connection (an internal lane, at a dead end or at any junction) the
maneuver reaches as far beyond the incoming lane's end as that internal lane does, where all of it
stays on the two roads' lanes, in the junction and on that internal lane; without one, and where
that does not fit, it ends before the lane's end."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import GeometryError, PlanningAt
from ..geometry import Line, Path, Pose
from ..geometry.gears import GearedPath, vehicle_pose
from ..geometry.turnaround import three_point_turn, three_point_turn_from, three_point_turn_options, u_turn
from .corridor import CHECK_DS_M, MEDIAN_GAP_M, corridor, inside, internal_lanes

_END_MARGIN_M = 0.1  # the maneuver stays this far before the incoming lane's end
_BAND_MARGIN_M = 0.05  # and this far inside the outer lane edges
_TOUCH_M = MEDIAN_GAP_M + 1e-9  # lanes closer than this (edge to edge) are one stretch of road


@dataclass
class Turnaround:
    """The turnaround from leg a to leg b: kind 'u_turn' or 'multi_point_turn'; `shape` a Path or
    GearedPath (vehicle poses) starting `back` m before a's lane end on its line and ending
    `ahead` m after b's start on b's line."""

    kind: str
    shape: object
    back: float
    ahead: float


def median_gap(network, road_a: str, road_b: str) -> float:
    """The lateral gap (m) between the leftmost lanes of road_a (at its end) and road_b (at its
    start), across a's last segment: about 0 for a painted centre line, more for a median."""
    la, lb = network.edge(road_a).getLanes()[-1], network.edge(road_b).getLanes()[-1]
    a = np.asarray(la.getShape(), float)[-2:, :2]
    d = a[1] - a[0]
    n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-12)
    off = abs(float((np.asarray(lb.getShape()[0][:2], float) - a[1]) @ n))
    return off - 0.5 * (la.getWidth() + lb.getWidth())


def _heading_near(shape: np.ndarray, at_end: bool, over_m: float) -> float:
    """The direction (rad) of a lane shape over its last (or first) over_m m."""
    p = shape[::-1] if at_end else shape
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    k = min(int(np.searchsorted(cum, min(over_m, cum[-1]))), len(p) - 1)
    d = (p[0] - p[k]) if at_end else (p[k] - p[0])
    return math.atan2(d[1], d[0])


def near_u_turn(network, jl, over_m: float = 5.0) -> bool:
    """Whether the left or right turn `jl` (JunctionLanes) turns within NEAR_U_EPS_RAD of
    antiparallel: the from-lane's direction over its last over_m m against the to-lane's over its
    first over_m m."""
    if jl.direction not in ("l", "L", "r", "R"):
        return False
    a = np.asarray(network.edge(jl.from_road).getLane(jl.from_lane).getShape(), float)[:, :2]
    b = np.asarray(network.edge(jl.to_road).getLane(jl.to_lane).getShape(), float)[:, :2]
    eps = math.remainder(_heading_near(b, False, over_m) - _heading_near(a, True, over_m) - math.pi, 2.0 * math.pi)
    return abs(eps) <= NEAR_U_EPS_RAD


def band(network, a, b, road_a: str, road_b: str) -> tuple[float, float] | None:
    """Lateral extent (m, left of a's line, positive) of the contiguous lanes of both roads around
    the end of a, holding a's line (0) and b's line; None when a gap wider than MEDIAN_GAP_M (a
    median) separates them."""
    spans = []
    A = a.point(a.raw_end, -1)
    for road, end in ((road_a, -1), (road_b, 0)):
        for lane in network.edge(road).getLanes():
            shape = np.asarray(lane.getShape(), float)[:, :2]
            off = float((shape[end] - A) @ a.n)
            hw = 0.5 * lane.getWidth()
            spans.append((off - hw, off + hw))
    spans.sort()
    w = float((b.point(b.raw_start, 0) - A) @ a.n)
    lo_need, hi_need = min(0.0, w), max(0.0, w)
    lo = hi = None
    for s0, s1 in spans:
        if lo is None or s0 > hi + _TOUCH_M:
            if lo is not None and lo <= lo_need and hi >= hi_need:
                break
            lo, hi = s0, s1
        else:
            hi = max(hi, s1)
    if not (lo <= lo_need and hi >= hi_need):
        return None
    return lo + _BAND_MARGIN_M, hi - _BAND_MARGIN_M


def _shape_at(kind: str, start: Pose, w: float, eps: float, band, params, like=None) -> object:
    if kind == "u_turn":
        return u_turn(start, w, eps, params.kappa_max, params.max_sharpness, params.turn_xc)
    return three_point_turn(start, w, eps, band, params.kappa_max, params.max_sharpness, like=like)


def _extent(shape, frame: Pose) -> tuple[float, float]:
    """min and max along `frame`'s heading of the shape's points, relative to the frame."""
    _, x, y, _, _ = shape.sample(0.05)
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    along = c * (x - frame.x) + s * (y - frame.y)
    return float(along.min()), float(along.max())


def _prefix(shape, line: float):
    """The shape with a straight line of `line` m before it (same start line)."""
    if line <= 1e-9:
        return shape
    first, gear = (shape.pieces[0] if isinstance(shape, GearedPath) else (shape, 1))
    s = first.start_pose
    start = Pose(s.x - line * math.cos(s.theta), s.y - line * math.sin(s.theta), s.theta)
    lead = Path(start, [Line(line)] + list(first.primitives))
    if isinstance(shape, GearedPath):
        return GearedPath([(lead, gear)] + list(shape.pieces[1:]))
    return lead


MAX_EPS_RAD = 0.2  # a turnaround's roads are at most this far off antiparallel
NEAR_U_EPS_RAD = 0.35  # a left or right turn this close to antiparallel may be turned around (a near-U-turn)


def _ends(a, b, junction: str, road_a: str, road_b: str, max_eps: float = MAX_EPS_RAD):
    """(eps, A, B0, w0): how far leg b is off antiparallel to leg a [rad], a's end and b's start
    points and b's start across a's direction [m]; PlanningAt (junction) beyond max_eps rad."""
    eps = math.remainder(b.angle - a.angle - math.pi, 2.0 * math.pi)
    if abs(eps) > max_eps:
        raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b}: the roads are "
                         f"{math.degrees(abs(eps)):.0f} degrees off antiparallel", None, junction)
    A = a.point(a.raw_end, -1)
    B0 = b.point(b.raw_start, 0)
    return eps, A, B0, float((B0 - A) @ a.n)


def plan_turnaround(network, a, b, junction: str, road_a: str, road_b: str, params) -> Turnaround:
    """The turnaround from leg a (ending at its lane's end) to leg b (starting at its lane's
    start): a U-turn where it fits, else a three-point turn. Raises PlanningAt (junction) with the
    widths when neither fits."""
    eps, A, B0, w0 = _ends(a, b, junction, road_a, road_b)
    lanes_band = band(network, a, b, road_a, road_b)
    if lanes_band is None:
        raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b}: a median separates "
                         "the roads' lanes and the junction has no internal lane for it", None, junction)
    reasons = []
    corr = None
    depth = _turnaround_depth(network, a, A, road_a, road_b)
    if math.isfinite(depth):
        # as deep as SUMO's own turnaround (its internal lane) reaches. Before the lane's end, the
        # front bumper crossed SUMO's turnaround lane (a U round the lanes' ends) on the near side
        # of its arc, where SUMO's map matching jumps from one of its arms to the other (3.5 m in
        # a 0.05 s step: an "implied speed" warning)
        corr = corridor(network, (road_a, road_b), (_Link(junction, road_a, road_b),))
        corr = corr[0], [(sh, r - _INSIDE_M) for sh, r in corr[1]]
    else:
        depth = None
    for kind in ("u_turn", "multi_point_turn"):
        try:
            return _fit(kind, a, b, A, B0, w0, eps, lanes_band, params, corr, depth=depth)
        except GeometryError as exc:
            reasons.append(str(exc))
    raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b} does not fit: "
                     + "; ".join(reasons), None, junction)


def plan_median_turnaround(network, a, b, jl, params, max_eps: float = MAX_EPS_RAD) -> Turnaround:
    """The turnaround from leg a to leg b across a median (the lanes of the two roads do not
    touch): a U-turn or a three-point turn within the lateral extent of both roads' lanes, placed
    where all of it stays on the lanes or in the junction (its polygon and the connection's
    internal lane, where the median can be crossed beyond the lanes' ends): the most compact
    three-point turns are tried first, each slid along the road from before a's lane end to
    beyond it. Also for a near-U-turn (a left or right turn within max_eps of antiparallel).
    Raises PlanningAt (junction) with the reasons when nothing fits."""
    key = (jl, params, float(a.raw_end), float(b.raw_start), a.angle, b.angle, max_eps)
    cache = _MEDIAN_CACHE.setdefault(network, {})
    if key not in cache:
        try:
            cache[key] = _median_turnaround(network, a, b, jl, params, max_eps)
        except PlanningAt as exc:
            cache[key] = exc
    out = cache[key]
    if isinstance(out, PlanningAt):
        raise out
    return out


_MEDIAN_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _median_turnaround(network, a, b, jl, params, max_eps: float = MAX_EPS_RAD) -> Turnaround:
    junction, road_a, road_b = jl.junction, jl.from_road, jl.to_road
    eps, A, B0, w0 = _ends(a, b, junction, road_a, road_b, max_eps)
    lo = hi = 0.0
    for road, end in ((road_a, -1), (road_b, 0)):
        for lane in network.edge(road).getLanes():
            off = float((np.asarray(lane.getShape(), float)[end, :2] - A) @ a.n)
            lo, hi = min(lo, off - 0.5 * lane.getWidth()), max(hi, off + 0.5 * lane.getWidth())
    lanes_band = (lo + _BAND_MARGIN_M, hi - _BAND_MARGIN_M)
    polygons, strips = corridor(network, (road_a, road_b), (jl,))
    corr = polygons, [(sh, r - _INSIDE_M) for sh, r in strips]  # a margin for the path sampled elsewhere
    reasons = []
    try:
        return _fit("u_turn", a, b, A, B0, w0, eps, lanes_band, params, corr)
    except GeometryError as exc:
        reasons.append(str(exc))
    # the deepest the junction reaches beyond a's lane end (its polygon, the internal lanes' strips)
    polygons, strips = corr
    depth = max([float(((pg - A) @ a.u).max()) for pg in polygons]
                + [float(((sh - A) @ a.u).max()) + r for sh, r in strips], default=0.0)
    origin = Pose(float(A[0]), float(A[1]), a.angle)
    for option in three_point_turn_options(w0, eps, lanes_band, params.kappa_max, params.max_sharpness):
        probe = three_point_turn_from(origin, option, params.kappa_max, params.max_sharpness)
        _, x, y, _, _ = probe.sample(CHECK_DS_M)
        pts = np.c_[x, y]
        along = (pts - A) @ a.u
        top = float(along.max())
        for back in np.arange(top + _END_MARGIN_M, top - depth, -_SLIDE_STEP_M):
            if inside(corr, pts - back * a.u).all():
                try:
                    return _fit("multi_point_turn", a, b, A, B0, w0, eps, lanes_band, params, corr,
                                backs=(float(back),), probe=probe)
                except GeometryError:
                    continue
    reasons.append(f"no three-point turn within {lanes_band[0]:.2f} m and {lanes_band[1]:.2f} m of road {road_a}'s "
                   f"lane line stays on the lanes and in the junction (which reaches {depth:.2f} m beyond the "
                   f"lane's end) with kappa_max = {params.kappa_max:g} 1/m and max_sharpness = "
                   f"{params.max_sharpness:g} 1/m^2")
    raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b} across a median does not "
                     "fit: " + "; ".join(reasons), None, junction)


_INSIDE_M = 0.03  # a turnaround across a median stays this far inside the lanes' and internal lanes' strips
_SLIDE_STEP_M = 0.25  # placements of a turnaround across a median tried this far apart along the road
_SLIDE_MAX_M = 12.0  # and up to this far beyond the lane's end


def _fit(kind, a, b, A, B0, w0, eps, band, params, corr=None, backs=None, probe=None,
         depth: float | None = None) -> Turnaround:
    """The turnaround of `kind` (like `probe` if given) ending before a's lane end; with a
    corridor `corr`, the first placement (`backs`: m before a's lane end; default from there on,
    moving along a past the lane's end) whose points are all in it. With `depth` (how far beyond a's
    lane end SUMO's turnaround lane reaches), the placements run the other way: from
    the one whose farthest point is that far beyond the lane's end back to before the lane's end
    (where none is in the corridor, that last one)."""
    origin = Pose(float(A[0]), float(A[1]), a.angle)
    probe = probe or _shape_at(kind, origin, w0, eps, band, params)
    lo, hi = _extent(probe, origin)
    back0 = hi + _END_MARGIN_M  # start this far before a's lane end
    behind = max(0.0, -lo)  # the maneuver reaches this far behind its start
    fallback = None
    if depth is not None:
        backs = list(np.arange(hi - depth, back0, _SLIDE_STEP_M)) if depth > -_END_MARGIN_M else []
        fallback = back0
    elif backs is None:
        backs = [back0] if corr is None else list(back0 - np.arange(0.0, back0 + _SLIDE_MAX_M, _SLIDE_STEP_M))
    if fallback is not None:
        backs = backs + [fallback]
    for back in backs:
        q = A - back * a.u
        start = Pose(float(q[0]), float(q[1]), a.angle)

        def miss(w: float):
            shape = _shape_at(kind, start, w, eps, band, params, probe if kind != "u_turn" else None)
            e = shape.end_pose
            return shape, float((np.array([e.x, e.y]) - B0) @ b.n)

        # the end lands on b's line: its offset from b's line is nearly affine in the lateral target (secant)
        w1, (shape, f1) = w0, miss(w0)
        w2, f2 = w0 + 1e-3, miss(w0 + 1e-3)[1]
        for _ in range(6):
            if abs(f1) <= 1e-9 or f1 == f2:
                break
            w1, w2, f2 = w1 - f1 * (w2 - w1) / (f2 - f1), w1, f1
            shape, f1 = miss(w1)
        if abs(f1) > 1e-6:
            raise GeometryError(f"{kind}: the end misses the far lane by {f1:.3g} m")
        if corr is not None and back != fallback:
            _, x, y, _, _ = shape.sample(CHECK_DS_M)
            if not inside(corr, np.c_[x, y]).all():
                continue
        e = shape.end_pose
        ahead = b.along(np.array([e.x, e.y])) - b.raw_start
        return Turnaround(kind, _prefix(shape, behind), back + behind, ahead)
    raise GeometryError(f"{kind}: leaves the lanes and the junction wherever it is placed along road {a.road}")


class _Link(NamedTuple):
    """The junction and roads of a turnaround, as `corridor` takes them."""

    junction: str
    from_road: str
    to_road: str


def _turnaround_depth(network, a, A, road_a: str, road_b: str) -> float:
    """How far beyond a's lane end (point A, along a) the centre line of SUMO's internal lane(s)
    from road_a to road_b reaches (SUMO's own vehicles turn round along it); -inf without one."""
    net = network.net
    lanes = [lane for c in network.edge(road_a).getOutgoing().get(network.edge(road_b), [])
             for lane in internal_lanes(net, c)]
    return max((float(((np.asarray(lane.getShape(), float)[:, :2] - A) @ a.u).max()) for lane in lanes),
               default=-math.inf)


__all__ = ["NEAR_U_EPS_RAD", "Turnaround", "band", "median_gap", "near_u_turn", "plan_median_turnaround",
           "plan_turnaround"]

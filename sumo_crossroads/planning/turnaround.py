"""Turnarounds (SUMO direction 't'): the last leg of the incoming road and the first leg of the
outgoing (antiparallel) one joined by a forward U-turn where the lanes are far enough apart for
kappa_max and max_sharpness, else by a three-point turn within the width of both roads' lanes.
The maneuver ends before the incoming lane's end, so it stays on the two roads."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError, PlanningAt
from ..geometry import Line, Path, Pose
from ..geometry.gears import GearedPath, vehicle_pose
from ..geometry.turnaround import three_point_turn, u_turn
from .corridor import MEDIAN_GAP_M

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


def plan_turnaround(network, a, b, junction: str, road_a: str, road_b: str, params) -> Turnaround:
    """The turnaround from leg a (ending at its lane's end) to leg b (starting at its lane's
    start): a U-turn where it fits, else a three-point turn. Raises PlanningAt (junction) with the
    widths when neither fits."""
    eps = math.remainder(b.angle - a.angle - math.pi, 2.0 * math.pi)
    if abs(eps) > 0.2:
        raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b}: the roads are "
                         f"{math.degrees(abs(eps)):.0f} degrees off antiparallel", None, junction)
    A = a.point(a.raw_end, -1)
    B0 = b.point(b.raw_start, 0)
    w0 = float((B0 - A) @ a.n)
    lanes_band = band(network, a, b, road_a, road_b)
    if lanes_band is None:
        raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b}: a median separates "
                         "the roads' lanes and the junction has no internal lane for it", None, junction)
    reasons = []
    for kind in ("u_turn", "multi_point_turn"):
        try:
            return _fit(kind, a, b, A, B0, w0, eps, lanes_band, params)
        except GeometryError as exc:
            reasons.append(str(exc))
    raise PlanningAt(f"junction {junction}: turnaround from road {road_a} to road {road_b} does not fit: "
                     + "; ".join(reasons), None, junction)


def _fit(kind, a, b, A, B0, w0, eps, band, params) -> Turnaround:
    origin = Pose(float(A[0]), float(A[1]), a.angle)
    probe = _shape_at(kind, origin, w0, eps, band, params)
    lo, hi = _extent(probe, origin)
    back = hi + _END_MARGIN_M  # start this far before a's lane end
    behind = max(0.0, -lo)  # the maneuver reaches this far behind its start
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
    e = shape.end_pose
    ahead = b.along(np.array([e.x, e.y])) - b.raw_start
    return Turnaround(kind, _prefix(shape, behind), back + behind, ahead)


__all__ = ["Turnaround", "band", "median_gap", "plan_turnaround"]

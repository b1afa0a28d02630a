"""Route geometry from the network: lane centre lines (SUMO lane shapes) -> straight legs joined at
corners -> one G2 Path (a turn at each corner, lane changes on the legs before the turns).

A leg is one straight segment of a driven lane. Consecutive legs meet at a corner: a vertex of a
lane's polyline, or at a junction the intersection of the incoming lane's last segment line and
the outgoing lane's first segment line. Where those lines are (nearly) parallel, or cross far from
the junction, a straight connector through the junction joins them (an S curve). Every corner
gets the symmetric turn (paper Fig. 4) for its deflection; its distance T = xc / cos(delta) from
the corner is shrunk (down to what kappa_max and max_sharpness allow) where neighbouring corners
are too close. At junctions named for it the legs follow the connection's internal lane instead
(via_shape); a turnaround joint (SUMO direction 't') holds a U-turn or three-point turn
(planning.turnaround) taking fixed lengths of the legs on both sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize_scalar

from ..errors import GeometryError, LaneChangeRoomError, PlanningAt, PlanningError
from ..geometry import Line, Path, Pose, lane_change, min_lane_change_length, min_xc, turn
from ..geometry.gears import GearedPath
from ..geometry.turnaround import u_turn_width
from .corridor import internal_lanes
from .lanes import LanePlan, RoadLanes
from .params import PlannerParams
from .turnaround import NEAR_U_EPS_RAD, Turnaround, band, plan_median_turnaround, plan_turnaround

_DEDUP_M = 0.05  # points of a lane shape closer than this are one point
_SIMPLIFY_M = 0.02  # Douglas-Peucker tolerance (SUMO writes coordinates to 0.01 m)
_COLLINEAR_RAD = 1e-7  # a smaller deflection is no turn
_COLLINEAR_M = 1e-3  # parallel lines closer than this are one line
_PARALLEL_M = 0.05  # lanes whose offset varies less than this over a segment are parallel there
_XC_MARGIN = 1.001  # xc stays this factor above sin(delta) / kappa_max (a pure arc is refused)
_EPS = 1e-9
_STUB_M = 3.0  # a near-U-turn starts from the incoming lane's last segment at least this long
# fit_turn_to's T to this (its search is given `steps` evaluations, enough to get there: the
# deviation can fall 1.7 m per m of T either side of its minimum, and 10 had stopped a 30 m arc's
# 108 degree corner 0.15 m short, 2 cm farther from its lane than a scan of 200 sizes)
_FIT_XATOL_M = 0.05
_FIT_REACH = 3.0  # fit_turn_to tries turns up to this many times the corner's distance from the lanes' ends
END_SLACK_M = 0.5  # a destination (departure) road this much shorter than its turn needs: the path ends past its end (starts before its start) [m]


def simplify(points) -> np.ndarray:
    """A lane shape without near-duplicate points and with nearly collinear points dropped
    (Douglas-Peucker, 2 cm): an (n, 2) array, n >= 2."""
    p = np.asarray(points, dtype=float)[:, :2]
    keep = [0]
    for i in range(1, len(p)):
        if math.dist(p[i], p[keep[-1]]) >= _DEDUP_M:
            keep.append(i)
    if keep[-1] != len(p) - 1:  # keep the lane's end point itself
        if len(keep) > 1:
            keep[-1] = len(p) - 1
        elif math.dist(p[-1], p[0]) > 0.0:
            keep.append(len(p) - 1)
    if len(keep) == 1:
        raise PlanningError(f"lane shape {points!r} has no length")
    p = p[keep]
    if len(p) == 2:
        return p
    mask = np.zeros(len(p), bool)
    mask[0] = mask[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = p[b] - p[a]
        norm = math.hypot(*d)
        rel = p[a + 1:b] - p[a]
        dist = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / norm if norm > 0 else np.hypot(rel[:, 0], rel[:, 1])
        k = int(np.argmax(dist))
        if dist[k] > _SIMPLIFY_M:
            m = a + 1 + k
            mask[m] = True
            stack += [(a, m), (m, b)]
    return p[mask]


@dataclass
class Leg:
    """A straight piece of the reference: lines parallel to `u` through origin + offsets[i] * n
    (lane changes go from one to the next; the last offset is 0), along-track t from origin.
    `t0`, `t1` are the along-track positions of the corners at its ends (set by the joints)."""

    origin: np.ndarray
    u: np.ndarray
    road: str | None
    lanes: tuple[int, ...]
    offsets: tuple[float, ...]
    raw_start: float  # along-track of the lane segment's start (entry line) and end (exit line)
    raw_end: float
    junction: str | None = None  # set for a connector through a junction
    par: tuple[float, float] = (-math.inf, math.inf)  # where lane changes may go
    t0: float = 0.0
    t1: float = 0.0
    lane_change_lengths: tuple[float, ...] = ()
    lane_change_min: float = 0.0  # each lane change at least this long
    early: bool = False  # lane changes placed from the leg's start (else ending at its end)

    def __post_init__(self) -> None:
        self.angle = math.atan2(self.u[1], self.u[0])
        self.n = np.array([-self.u[1], self.u[0]])
        self.t0, self.t1 = self.raw_start, self.raw_end

    def point(self, t: float, line: int) -> np.ndarray:
        return self.origin + t * self.u + self.offsets[line] * self.n

    def along(self, p: np.ndarray) -> float:
        return float((p - self.origin) @ self.u)

    @property
    def num_lane_changes(self) -> int:
        return len(self.offsets) - 1

    @property
    def is_shift(self) -> bool:
        """A lateral shift within one lane (see _shifted), not a lane change."""
        return len(self.lanes) > 1 and len(set(self.lanes)) == 1


@dataclass
class Joint:
    """The corner between legs[i] and legs[i + 1]: kind 'turn' (junction), 'smoothing' (lane shape
    vertex), 's_curve' (connector through a junction), or a turnaround ('u_turn',
    'multi_point_turn': `turnaround` holds its shape, T is its length on legs[i] and T_after on
    legs[i + 1], both fixed); deflection rad, T m from the corner."""

    kind: str
    deflection: float
    road: str | None
    junction: str | None
    T: float = 0.0
    T_min: float = 0.0
    T_after: float | None = None
    turnaround: Turnaround | None = None

    @property
    def T_next(self) -> float:
        """The length the joint takes on the leg after it."""
        return self.T if self.T_after is None else self.T_after


def _unit(v) -> tuple[np.ndarray, float]:
    n = math.hypot(v[0], v[1])
    return np.asarray(v, float) / n, n


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def _lane_shape(network, road: str, index: int, cache: dict) -> np.ndarray:
    key = (road, index)
    if key not in cache:
        lane = network.edge(road).getLane(index)
        cache[key] = simplify(lane.getShape())
    return cache[key]


def _segment_legs(road: str, lane: int, p: np.ndarray, first: int, last: int) -> list[Leg]:
    legs = []
    for i in range(first, last):
        u, length = _unit(p[i + 1] - p[i])
        legs.append(Leg(p[i].copy(), u, road, (lane,), (0.0,), 0.0, length))
    return legs


def _parallel_segment(q: np.ndarray, origin: np.ndarray, u: np.ndarray, lo: float, hi: float):
    """The segment of polyline q parallel to the line (origin, u) overlapping [lo, hi] along it:
    (segment index, lateral offset, overlap lo, overlap hi) or None."""
    n = np.array([-u[1], u[0]])
    for j in range(len(q) - 1):
        a, b = q[j] - origin, q[j + 1] - origin
        oa, ob = float(a @ n), float(b @ n)
        ta, tb = float(a @ u), float(b @ u)
        if abs(oa - ob) > _PARALLEL_M or tb <= ta:
            continue
        o_lo, o_hi = max(lo, ta), min(hi, tb)
        if o_hi > o_lo:
            return j, 0.5 * (oa + ob), o_lo, o_hi, ta
    return None


def _shifted(legs: list[Leg], shift_in: float, shift_out: float, params: PlannerParams) -> list[Leg]:
    """The legs of a road without lane changes with its first leg starting shift_in m and its
    last leg ending shift_out m left of the lane's centre line (negative: right), a lane shift
    (an S curve within the lane, like a lane change) back to the centre line on each."""
    def shift(leg: Leg, start: float, end: float) -> Leg:
        lanes = (leg.lanes[0],) * (2 if abs(start - end) > _EPS else 1)
        out = Leg(leg.origin + end * leg.n, leg.u, leg.road, lanes, ((start - end, 0.0) if len(lanes) == 2 else (0.0,)),
                  leg.raw_start, leg.raw_end)
        if len(lanes) == 2:
            out.lane_change_min = max(min_lane_change_length(abs(start - end), params.kappa_max, params.max_sharpness), 0.1)
            out.early = abs(end) < _EPS  # back to the centre line: right after the turn before it
        return out

    legs = list(legs)
    if len(legs) == 1:
        return [shift(legs[0], shift_in, shift_out)]
    if shift_in:
        legs[0] = shift(legs[0], shift_in, 0.0)
    if shift_out:
        legs[-1] = shift(legs[-1], 0.0, shift_out)
    return legs


def _road_legs(network, rl: RoadLanes, params: PlannerParams, cache: dict, shift_in: float = 0.0,
               shift_out: float = 0.0) -> list[Leg]:
    """The legs of one road: the entry lane's segments, the lane-change leg, the exit lane's.
    On a road without lane changes the first leg may start shift_in m and the last end shift_out m
    left of the lane's centre line (see _shifted)."""
    px = _lane_shape(network, rl.road, rl.exit_lane, cache)
    if rl.num_lane_changes == 0:
        legs = _segment_legs(rl.road, rl.exit_lane, px, 0, len(px) - 1)
        return _shifted(legs, shift_in, shift_out, params) if shift_in or shift_out else legs
    m = rl.num_lane_changes
    pe = _lane_shape(network, rl.road, rl.entry_lane, cache)
    t90 = params.turn_xc / math.cos(math.pi / 4)
    wanted = m * (params.lane_change_length + params.lane_change_gap) + 2.0 * t90
    best = None
    for i in range(len(px) - 2, -1, -1):  # the exit lane's segments, last first
        u, length = _unit(px[i + 1] - px[i])
        lo, hi, offsets, j_entry, t_entry = 0.0, length, [], None, 0.0
        for lane in rl.lanes[:-1]:
            found = _parallel_segment(_lane_shape(network, rl.road, lane, cache), px[i], u, lo, hi)
            if found is None:
                break
            j, off, lo, hi, ta = found
            offsets.append(off)
            if lane == rl.entry_lane:
                j_entry, t_entry = j, ta
        else:
            cand = (i, u, length, tuple(offsets), lo, hi, j_entry, t_entry)
            if hi - lo >= wanted:
                best = cand
                break
            if best is None or hi - lo > best[5] - best[4]:
                best = cand
    if best is None:
        raise LaneChangeRoomError(
            f"road {rl.road}: no straight stretch where lanes {rl.entry_lane} to {rl.exit_lane} run parallel "
            "for the lane changes", rl.road
        )
    i, u, length, offsets, lo, hi, j_entry, t_entry = best
    widths = [b - a for a, b in zip(offsets, offsets[1:] + (0.0,))]
    leg = Leg(px[i].copy(), u, rl.road, rl.lanes, offsets + (0.0,), t_entry, length, par=(lo, hi))
    leg.lane_change_min = max(max(min_lane_change_length(w, params.kappa_max, params.max_sharpness), 0.1)
                              for w in widths)
    return _segment_legs(rl.road, rl.entry_lane, pe, 0, j_entry) + [leg] + _segment_legs(rl.road, rl.exit_lane, px, i + 1, len(px) - 1)


def _corner(a: Leg, b: Leg, t_pref: float):
    """The corner point between a's exit line and b's entry line, or None when a connector is needed
    (parallel and offset, or crossing far from the lanes' ends). For collinear legs the midpoint."""
    A, B = a.point(a.raw_end, -1), b.point(b.raw_start, 0)
    d = _wrap(b.angle - a.angle)
    gap = B - A
    if abs(d) < _COLLINEAR_RAD:
        if abs(float(gap @ a.n)) < _COLLINEAR_M and float(gap @ a.u) >= -_COLLINEAR_M:
            return 0.5 * (A + B)
        return None
    cross = a.u[0] * b.u[1] - a.u[1] * b.u[0]
    s = (gap[0] * b.u[1] - gap[1] * b.u[0]) / cross
    C = A + s * a.u
    reach = math.hypot(*gap) + 2.0 * t_pref + 1.0
    if math.dist(C, A) > reach or math.dist(C, B) > reach:
        return None
    if a.along(C) <= a.raw_start or b.along(C) >= b.raw_end:
        return None
    return C


def _connector(a: Leg, b: Leg, junction: str, params: PlannerParams) -> Leg:
    """A straight connector from a's exit line to b's entry line, reaching back and ahead by half a
    lane change length (less on short lanes)."""
    h_a = min(0.5 * params.lane_change_length, 0.45 * (a.raw_end - a.raw_start))
    h_b = min(0.5 * params.lane_change_length, 0.45 * (b.raw_end - b.raw_start))
    A = a.point(a.raw_end - h_a, -1)
    B = b.point(b.raw_start + h_b, 0)
    u, length = _unit(B - A)
    return Leg(A, u, None, (), (0.0,), 0.0, length, junction=junction)


def _half(deflection: float) -> float:
    return 0.5 * abs(deflection)


def connection(network, jl):
    """The sumolib connection from lane jl.from_lane of road jl.from_road to lane jl.to_lane of
    jl.to_road, or None."""
    conns = network.edge(jl.from_road).getOutgoing().get(network.edge(jl.to_road), [])
    return next((c for c in conns if c.getFromLane().getIndex() == jl.from_lane
                 and c.getToLane().getIndex() == jl.to_lane), None)


def via_shape(network, jl) -> np.ndarray | None:
    """The centre line of the junction's internal lane(s) (SUMO's `via` lane of the connection
    taken, and the internal lanes after it), simplified; None without internal lanes."""
    c = connection(network, jl)
    if c is None or not c.getViaLaneID():
        return None
    # an internal lane may continue into another one (an internal junction: a left turn's waiting point)
    points = [p[:2] for lane in internal_lanes(network.net, c) for p in lane.getShape()]
    end = c.getToLane().getShape()[0][:2]
    if math.dist(points[-1], end) > _DEDUP_M:
        points.append(end)
    start = c.getFromLane().getShape()[-1][:2]
    if math.dist(points[0], start) > _DEDUP_M:
        points.insert(0, start)
    return simplify(points)


def _shift_at(shift: dict, jl) -> float:
    """The lateral offset (m, + left) of the lanes' lines at junction jl's turn: shift[junction] m
    to the outside of the turn (left of a right turn, right of a left one); 0 elsewhere."""
    o = shift.get(jl.junction, 0.0)
    if not o or jl.direction not in ("r", "R", "l", "L"):
        return 0.0
    return o if jl.direction in ("r", "R") else -o


def build_legs(network, lanes: LanePlan, params: PlannerParams, via: frozenset = frozenset(),
               merged: frozenset = frozenset(), around: frozenset = frozenset(),
               shift: dict | None = None) -> tuple[list[Leg], list[Joint]]:
    """Legs and joints of the whole route, corners set (t0, t1), T not yet fitted. At the
    junctions named in `via` the legs follow the connection's internal lane (via_shape) instead
    of meeting at one corner. `merged`: indices k of roads whose lane changes are folded into the
    turn of the junction before them (road k - 1's lane joins road k's exit lane there, as one
    turn or S curve through the junction; SUMO's connection still enters road k on its entry
    lane). `around`: junction ids of near-U-turns (left or right turns nearly antiparallel,
    see turnaround.near_u_turn) turned around as across a median (a U-turn or three-point turn
    on the lanes and in the junction), from the incoming road's last leg longer than _STUB_M.
    `shift`: {junction id: m}: the turn there is taken that far to the outside of the turn within
    the lanes (on roads without lane changes; a lane shift before and after it)."""
    cache: dict = {}
    shift = shift or {}
    per_road = [_road_legs(network, replace(rl, entry_lane=rl.exit_lane) if k in merged else rl, params, cache,
                           _shift_at(shift, lanes.junctions[k - 1]) if k > 0 else 0.0,
                           _shift_at(shift, lanes.junctions[k]) if k < len(lanes.junctions) else 0.0)
                for k, rl in enumerate(lanes.roads)]
    t_pref = params.turn_xc / math.cos(math.pi / 4)
    legs: list[Leg] = []
    joints: list[Joint] = []

    def add_joint(a: Leg, b: Leg, C: np.ndarray, kind: str, road, junction) -> None:
        a.t1 = a.along(C)
        b.t0 = b.along(C)
        d = _wrap(b.angle - a.angle)
        joints.append(Joint(kind, d if abs(d) >= _COLLINEAR_RAD else 0.0, road, junction))

    def join(a: Leg, b: Leg, kind: str, road, junction) -> None:
        C = _corner(a, b, t_pref)
        if C is not None:
            add_joint(a, b, C, kind, road, junction)
            return
        if kind == "smoothing":  # consecutive segments of one simplified lane shape meet at a vertex
            raise PlanningError(f"road {road}: lane shape segments do not meet (internal error)")
        c = _connector(a, b, junction, params)
        add_joint(a, c, c.point(0.0, 0), "s_curve", None, junction)
        legs.append(c)
        add_joint(c, b, c.point(c.raw_end, 0), "s_curve", None, junction)

    def turn_around(a: Leg, b: Leg, junction: str, shape=None) -> None:
        shape = shape or plan_turnaround(network, a, b, junction, a.road, b.road, params)
        a.t1, b.t0 = a.raw_end, b.raw_start
        joints.append(Joint(shape.kind, _wrap(b.angle - a.angle), None, junction, shape.back, shape.back,
                            shape.ahead, shape))

    for k, road_legs in enumerate(per_road):
        for i, leg in enumerate(road_legs):
            if legs:
                if i == 0:
                    jl = lanes.junctions[k - 1]
                    if jl.junction in around and jl.direction != "t":
                        while (legs[-1].raw_end - legs[-1].raw_start < _STUB_M and len(legs) > 1
                               and legs[-2].road == legs[-1].road and joints[-1].kind == "smoothing"):
                            del legs[-1], joints[-1]  # a stub of the lane's end bending into the turn
                        turn_around(legs[-1], leg, jl.junction, plan_median_turnaround(
                            network, legs[-1], leg, jl, params, NEAR_U_EPS_RAD))
                        legs.append(leg)
                        continue
                    shape = None
                    if jl.junction in via and jl.direction != "t" or (
                            jl.direction == "t" and band(network, legs[-1], leg, legs[-1].road, leg.road) is None):
                        shape = via_shape(network, jl)  # along the internal lane (a turnaround across a median)
                    if jl.direction == "t" and shape is not None:
                        try:
                            check_median_u_turn(legs[-1], leg, jl, params)
                        except PlanningAt as exc:  # no U-turn along the internal lane: a multi-point turn
                            try:
                                turn_around(legs[-1], leg, jl.junction, plan_median_turnaround(
                                    network, legs[-1], leg, jl, params))
                            except PlanningAt as more:
                                raise PlanningAt(f"{exc}; {str(more).split(': ', 1)[1]}", None, jl.junction) from None
                            legs.append(leg)
                            continue
                    if jl.direction == "t" and shape is None:
                        turn_around(legs[-1], leg, jl.junction)
                    elif shape is not None and len(shape) >= 2:
                        for q0, q1 in zip(shape[:-1], shape[1:]):
                            u, length = _unit(q1 - q0)
                            inner = Leg(q0.copy(), u, None, (), (0.0,), 0.0, length, junction=jl.junction)
                            join(legs[-1], inner, "turn", None, jl.junction)
                            legs.append(inner)
                        join(legs[-1], leg, "turn", None, jl.junction)
                    else:
                        join(legs[-1], leg, "turn", None, jl.junction)
                else:
                    join(legs[-1], leg, "smoothing", leg.road, None)
            legs.append(leg)
    return legs, joints


def check_median_u_turn(a: Leg, b: Leg, jl, params: PlannerParams) -> None:
    """PlanningAt with the widths when a turnaround across a median (along the junction's internal
    lane) cannot be a U-turn within kappa_max and max_sharpness."""
    eps = _wrap(b.angle - a.angle - math.pi)
    w = abs(float((b.point(b.raw_start, 0) - a.point(a.raw_end, -1)) @ a.n))
    need = u_turn_width(eps, params.kappa_max, params.max_sharpness)
    if w < need:
        raise PlanningAt(f"junction {jl.junction}: turnaround from road {jl.from_road} to road {jl.to_road} across a "
                         f"median: the lanes' centre lines are {w:.2f} m apart, a U-turn needs {need:.2f} m "
                         f"(kappa_max = {params.kappa_max} 1/m, max_sharpness = {params.max_sharpness} 1/m^2)",
                         None, jl.junction)


def _leg_name(leg: Leg) -> str:
    return f"road {leg.road}" if leg.road is not None else f"the connector through junction {leg.junction}"


class _ShortLeg(Exception):
    def __init__(self, index: int, message: str, missing: float = math.inf):
        super().__init__(message)
        self.index = index
        self.missing = missing  # how much more room [m] its turns need at the least


def fit(legs: list[Leg], joints: list[Joint], params: PlannerParams) -> None:
    """fit_turns, dropping interior legs too short for their corners' turns (a short piece of a
    lane shape, or a very short road): the neighbouring legs then meet at one corner; a departure
    lane's first segment too short for the bend after it is dropped (the path starts at the bend),
    and so is a destination lane's last one shorter than _STUB_M after its last bend (the path
    ends at the bend, on the lane); a destination road up to END_SLACK_M shorter than the turn into
    it needs is driven that much past its end, and a departure from the start of a road up to
    END_SLACK_M shorter than the turn out of it needs starts that much before it.
    Edits the lists in place. Raises PlanningError when a leg cannot be dropped."""
    t_pref = params.turn_xc / math.cos(math.pi / 4)
    while True:
        try:
            return fit_turns(legs, joints, params)
        except _ShortLeg as short:
            i = short.index
            around = [j for j in joints[max(i - 1, 0):i + 1] if j.turnaround is not None]
            if around:  # the turnaround leaves the road too short: located at its junction (a reroute avoids it)
                raise PlanningAt(str(short), None, around[0].junction) from None
            if legs[i].num_lane_changes and legs[i].is_shift:  # a shifted turn that does not fit
                raise PlanningAt(str(short), legs[i].road) from None
            if legs[i].num_lane_changes:
                raise LaneChangeRoomError(str(short), legs[i].road) from None
            if i == 0 and len(legs) > 1 and joints[0].kind == "smoothing":
                del legs[0], joints[0]  # a stub before the departure lane's first bend: start at the bend
                continue
            if (i == len(legs) - 1 and i > 0 and joints[-1].kind == "smoothing"
                    and legs[i].raw_end - legs[i].raw_start < _STUB_M):
                del legs[-1], joints[-1]  # a stub after the destination lane's last bend: end at the bend
                legs[-1].t1 = legs[-1].raw_end
                continue
            if i == len(legs) - 1 and i > 0 and short.missing <= END_SLACK_M:
                # a destination road a few centimetres shorter than its turn needs: the path ends
                # that much past its end (where SUMO's arrival is: SUMO maps the front onto it)
                legs[i].t1 += short.missing + 2.0 * _EPS
                continue
            if i == 0 and len(legs) > 1 and short.missing <= END_SLACK_M and legs[0].t0 <= legs[0].raw_start + _EPS:
                # departing from the start of a road a few centimetres shorter than its turn needs:
                # the path starts that much before it (the front bumper, ahead of the path's point,
                # is on the road: SUMO has the ego there)
                legs[0].t0 -= short.missing + 2.0 * _EPS
                continue
            if not (0 < i < len(legs) - 1):
                raise PlanningAt(str(short), legs[i].road, legs[i].junction) from None
            a, b = legs[i - 1], legs[i + 1]
            C = _corner(a, b, t_pref)
            if C is None:
                raise PlanningAt(str(short), legs[i].road, legs[i].junction) from None
            ja, jb = joints[i - 1], joints[i]
            first = next((j for j in (ja, jb) if j.kind == "turn"), None) or next(
                (j for j in (ja, jb) if j.kind == "s_curve"), ja)
            a.t1, b.t0 = a.along(C), b.along(C)
            d = _wrap(b.angle - a.angle)
            joints[i - 1:i + 1] = [Joint(first.kind, d if abs(d) >= _COLLINEAR_RAD else 0.0, first.road, first.junction)]
            del legs[i]


def min_turn_xc(delta: float, params: PlannerParams) -> float:
    """The smallest xc of a turn with half deflection delta within kappa_max and max_sharpness
    (slightly above the bounds, so that the turn is feasible)."""
    return max(_XC_MARGIN * math.sin(delta) / params.kappa_max,
               (1.0 + 1e-6) * min_xc(delta, params.kappa_max, params.max_sharpness))


def fit_turns(legs: list[Leg], joints: list[Joint], params: PlannerParams) -> None:
    """Set each joint's T: xc = turn_xc where the neighbouring corners leave room, else shrunk
    (never below min_turn_xc: kappa_max and max_sharpness); each leg keeps room for its lane changes at their
    shortest. Raises PlanningError naming the road and the lengths."""
    kappa_max = params.kappa_max
    for j in joints:
        if j.turnaround is not None:
            continue
        delta = _half(j.deflection)
        if delta == 0.0:
            j.T = j.T_min = 0.0
            continue
        if delta >= 0.5 * math.pi - 1e-6:
            where = f"junction {j.junction}" if j.junction else f"road {j.road}"
            raise PlanningAt(f"{where}: a deflection of {math.degrees(j.deflection):.1f} degrees (a hairpin) cannot be turned",
                             j.road, j.junction)
        c = math.cos(delta)
        j.T = params.turn_xc / c
        j.T_min = min_turn_xc(delta, params) / c
    n = len(legs)
    for _ in range(4 * n + 10):
        changed = False
        for i, leg in enumerate(legs):
            jin = joints[i - 1] if i > 0 else None
            jout = joints[i] if i < n - 1 else None
            t_in, t_out = (jin.T_next if jin else 0.0), (jout.T if jout else 0.0)
            reserve = leg.num_lane_changes * leg.lane_change_min
            room = leg.t1 - leg.t0 - reserve
            if t_in + t_out <= room + _EPS:
                continue
            min_in = (jin.T_min if jin.turnaround is None else jin.T_next) if jin else 0.0
            min_out = jout.T_min if jout else 0.0
            if min_in + min_out > room + _EPS:
                need = f"turns needing at least {min_in:.2f} m + {min_out:.2f} m"
                if reserve:
                    what = "lane shift(s) within the lane" if leg.is_shift else "lane change(s)"
                    need += f" and {leg.num_lane_changes} {what} of at least {leg.lane_change_min:.2f} m each"
                raise _ShortLeg(i, (
                    f"{_leg_name(leg)}: {leg.t1 - leg.t0:.2f} m between corners is too short for {need} "
                    f"(kappa_max = {kappa_max} 1/m, max_sharpness = {params.max_sharpness} 1/m^2)"
                ), min_in + min_out - room)
            f = room / (t_in + t_out)
            new_in, new_out = max(min_in, t_in * f), max(min_out, t_out * f)
            if new_in + new_out > room:
                if new_in == min_in:
                    new_out = room - min_in
                else:
                    new_in = room - min_out
            if jin and jin.turnaround is None:
                jin.T = new_in
            if jout and jout.turnaround is None:
                jout.T = new_out
            changed = True
        if not changed:
            return
    raise PlanningError("turn sizes did not settle (internal error)")


def place_lane_changes(leg: Leg, lo: float, hi: float, params: PlannerParams) -> list[tuple[float, float]]:
    """(start, length) along the leg of each lane change: lane_change_length each with
    lane_change_gap after each, the last ending gap before `hi`; on a short leg the gaps shrink
    first, then the lane changes (not below what kappa_max allows)."""
    m = leg.num_lane_changes
    lo, hi = max(lo, leg.par[0]), min(hi, leg.par[1])
    room = hi - lo
    length, gap = params.lane_change_length, params.lane_change_gap
    if room < m * (length + gap):
        if room >= m * length:
            gap = (room - m * length) / m
        else:
            gap, length = 0.0, room / m
            if length < leg.lane_change_min - _EPS:
                error = PlanningAt if leg.is_shift else LaneChangeRoomError
                raise error(
                    f"road {leg.road}: {max(room, 0.0):.2f} m of straight lane for {m} lane change(s), each needing "
                    f"at least {leg.lane_change_min:.2f} m (kappa_max = {params.kappa_max} 1/m, "
                    f"max_sharpness = {params.max_sharpness} 1/m^2)", leg.road
                )
    start = lo + gap if leg.early else hi - m * (length + gap)
    return [(start + k * (length + gap), length) for k in range(m)]


@dataclass(frozen=True)
class Maneuver:
    """One piece of the plan. kind: 'straight', 'lane_change', 'turn' (at a junction), 'smoothing'
    (a bend of a lane's shape) or 's_curve' (through a junction between offset lanes). `road` for
    maneuvers on a road, `junction` for those through a junction; lanes are SUMO indices, from_lane
    on from_road and to_lane on to_road; s in m along the path; peak_kappa = max |kappa|, 1/m."""

    kind: str
    road: str | None
    junction: str | None
    from_road: str
    to_road: str
    from_lane: int
    to_lane: int
    s_start: float
    s_end: float
    peak_kappa: float


def _peak(primitives) -> float:
    return max(max(abs(p.kappa_start), abs(p.kappa_end)) for p in primitives)


def realize(legs: list[Leg], joints: list[Joint], params: PlannerParams, lanes: LanePlan,
            spans: list | None = None) -> tuple[Path | GearedPath, list[Maneuver]]:
    """The Path through the fitted legs and joints (a GearedPath when a turnaround has reverse
    pieces), and its maneuvers; `spans` (if given) gets (s_start, s_end, joint index) of each
    joint's turn."""
    kappa_max = params.kappa_max
    prims: list = []
    segments: list = []  # (start pose of travel, primitives, gear) of each piece between cusps
    out: list[Maneuver] = []
    s = 0.0
    ends: list = []  # ((road, lane) at the leg's start, (road, lane) at its end); connectors None
    for leg in legs:
        ends.append(((leg.road, leg.lanes[0]), (leg.road, leg.lanes[-1])) if leg.road is not None else None)
    for i, leg in enumerate(legs):
        if ends[i] is None:
            ends[i] = (ends[i - 1][1], ends[i - 1][1])  # a connector continues the road leg before it

    def emit(kind, road, junction, frm, to, new_prims) -> None:
        nonlocal s
        length = sum(p.length for p in new_prims)
        peak = _peak(new_prims)
        prev = out[-1] if out else None
        if prev and kind in ("straight", "s_curve") and prev.kind == kind and prev.road == road \
                and prev.junction == junction and (prev.to_road, prev.to_lane) == frm and abs(prev.s_end - s) < 1e-9:
            out[-1] = Maneuver(kind, road, junction, prev.from_road, to[0], prev.from_lane, to[1], prev.s_start,
                               s + length, max(prev.peak_kappa, peak))
        else:
            out.append(Maneuver(kind, road, junction, frm[0], to[0], frm[1], to[1], s, s + length, peak))
        prims.extend(new_prims)
        s += length

    first = legs[0]
    p0 = first.point(first.t0, 0)
    start = Pose(float(p0[0]), float(p0[1]), first.angle)
    segments.append((start, prims, 1))
    pose = start
    heading = first.angle
    carry = 0.0  # deflections too small to turn, added to the next turn
    for i, leg in enumerate(legs):
        jin = joints[i - 1] if i > 0 else None
        jout = joints[i] if i < len(legs) - 1 else None
        t = leg.t0 + (jin.T_next if jin else 0.0)
        t_end = leg.t1 - (jout.T if jout else 0.0)
        frm = ends[i][0]
        kind = "straight" if leg.road is not None else "s_curve"
        lane_k = 0
        changes = place_lane_changes(leg, t, t_end, params) if leg.num_lane_changes else []

        def straight(t_a: float, t_b: float, lane: tuple) -> None:
            nonlocal pose
            if t_b - t_a < -1e-6:
                raise PlanningError(f"{_leg_name(leg)}: negative straight length {t_b - t_a:.3g} m (internal error)")
            if t_b - t_a > _EPS:
                emit(kind, leg.road, leg.junction, lane, lane, [Line(t_b - t_a)])
                q = leg.point(t_b, lane_k)
                pose = Pose(float(q[0]), float(q[1]), heading)

        for t_lc, length in changes:
            here = (leg.road, leg.lanes[lane_k])
            straight(t, t_lc, here)
            w = leg.offsets[lane_k + 1] - leg.offsets[lane_k]
            try:
                p = lane_change(pose, w, length, kappa_max, params.max_sharpness)
            except GeometryError as exc:
                raise PlanningAt(f"road {leg.road}: lane change: {exc}", leg.road) from None
            emit("lane_shift" if leg.is_shift else "lane_change", leg.road, None, here,
                 (leg.road, leg.lanes[lane_k + 1]), p.primitives)
            pose = p.end_pose
            lane_k += 1
            t = t_lc + length
        straight(t, t_end, ends[i][1] if leg.road is not None else frm)
        if jout is None:
            continue
        # the pose at the turn's start, from the geometry (not the accumulated primitives)
        q = leg.point(t_end, -1)
        pose = Pose(float(q[0]), float(q[1]), heading)
        if jout.turnaround is not None:
            s_start = s
            pose = _turn_around(jout, pose, segments)
            prims = segments[-1][1]
            s = s_start + jout.turnaround.shape.length
            heading += jout.deflection + carry
            carry = 0.0
            out.append(Maneuver(jout.kind, None, jout.junction, ends[i][1][0], ends[i + 1][0][0], ends[i][1][1],
                                ends[i + 1][0][1], s_start, s, _peak(jout.turnaround.shape.primitives)))
            continue
        d = jout.deflection + carry
        if jout.T == 0.0 or abs(d) < _COLLINEAR_RAD:
            carry = d
            nxt = ends[i + 1][0]
            if out and (out[-1].to_road, out[-1].to_lane) != nxt:  # straight on through a junction
                out[-1] = replace(out[-1], to_road=nxt[0], to_lane=nxt[1])
            continue
        carry = 0.0
        xc = jout.T * math.cos(_half(jout.deflection))
        try:
            p = turn(pose, d, xc, kappa_max, params.max_sharpness)
        except GeometryError as exc:
            where = f"junction {jout.junction}" if jout.junction else f"road {jout.road}"
            raise PlanningAt(f"{where}: turn: {exc}", jout.road, jout.junction) from None
        heading += d
        if spans is not None:
            spans.append((s, s + p.length, i))
        emit(jout.kind, jout.road, jout.junction, ends[i][1], ends[i + 1][0], p.primitives)
        pose = p.end_pose
    if len(segments) == 1:
        return Path(start, prims), out
    return GearedPath([(Path(st, pr), g) for st, pr, g in segments]), out


def _turn_around(joint: Joint, pose: Pose, segments: list) -> Pose:
    """Append the turnaround's pieces to `segments` from `pose` (its start, checked); the pose
    after it."""
    shape = joint.turnaround.shape
    st = shape.start_pose
    if math.hypot(st.x - pose.x, st.y - pose.y) > 1e-6 or abs(math.remainder(st.theta - pose.theta, 2 * math.pi)) > 1e-6:
        raise PlanningError(f"junction {joint.junction}: turnaround does not start where the lane leaves it "
                            "(internal error)")
    pieces = shape.pieces if isinstance(shape, GearedPath) else ((shape, 1),)
    segments[-1][1].extend(pieces[0][0].primitives)
    for piece, gear in pieces[1:]:
        segments.append((piece.start_pose, list(piece.primitives), gear))
    if pieces[-1][1] < 0:
        raise PlanningError(f"junction {joint.junction}: turnaround ends in reverse (internal error)")
    return shape.end_pose



def joint_turn(legs: list[Leg], joints: list[Joint], i: int, T: float, kappa_max: float,
               max_sharpness: float | None = None) -> Path:
    """The turn of joints[i] alone, T m from its corner (as realize places it), with the straight
    pieces between it and the ends of the lanes it joins (the parts of the path its T moves)."""
    a, b, joint = legs[i], legs[i + 1], joints[i]
    t_a, t_b = min(a.raw_end, a.t1 - T), max(b.raw_start, b.t0 + T)
    q = a.point(t_a, -1)
    start = Pose(float(q[0]), float(q[1]), a.angle)
    pieces = [Line(a.t1 - T - t_a)] if a.t1 - T - t_a > _EPS else []
    pose = Path(start, pieces).end_pose if pieces else start
    xc = T * math.cos(_half(joint.deflection))
    pieces += list(turn(pose, joint.deflection, xc, kappa_max, max_sharpness).primitives)
    if t_b - (b.t0 + T) > _EPS:
        pieces.append(Line(t_b - b.t0 - T))
    return Path(start, pieces)


def shrink_turn(legs: list[Leg], joints: list[Joint], i: int, kappa_max: float, leaves,
                scan: int = 8, steps: int = 8) -> bool:
    """Shrink joints[i].T (so its xc) towards its floor T_min (kappa_max and max_sharpness) to the
    largest T whose turn does not leave the corridor (`leaves(path)`, see joint_turn): a scan of
    `scan` values from T down to the floor, then bisection between the first clean one and the
    one above it. False (T unchanged) when no scanned value is clean."""
    joint = joints[i]
    floor, top = joint.T_min, joint.T
    if not (0.0 < floor < top):
        return False
    grid = np.linspace(top, floor, scan + 1)[1:]
    bad = top
    for good in grid:
        if not leaves(joint_turn(legs, joints, i, float(good), kappa_max)):
            break
        bad = float(good)
    else:
        return False
    good = float(good)
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        if leaves(joint_turn(legs, joints, i, mid, kappa_max)):
            bad = mid
        else:
            good = mid
    joint.T = good
    return True


def fit_turn_to(legs: list[Leg], joints: list[Joint], i: int, params: PlannerParams, deviation,
                scan: int = 6, steps: int = 30) -> float:
    """Set joints[i].T (a junction's corner turn) to the T between its floor T_min and the room its
    legs leave it (their other turns and their lane changes at lane_change_length kept; at most
    _FIT_REACH times the corner's distance from the lanes' ends plus turn_xc) whose turn lies
    nearest a connection's lanes: the smallest `deviation(path)` [m] of joint_turn's path,
    by a scan of `scan` + 1 values and a bounded search (scipy's) around the best. turn_xc suits a
    junction whose internal lane bends like the paper's; a wider one is followed by a larger turn
    (rand5's junction 1, an 87 degree left turn: xc 5 m left the lane by 1.5 m; the fitted turn
    keeps within 0.28 m at a peak curvature of 0.14 1/m and a sharpness of 0.014 1/m^2, where
    following the internal lane's five vertices took kappa_max and max_sharpness three times).
    Returns the deviation at the T set."""
    joint = joints[i]
    a, b = legs[i], legs[i + 1]
    t_before = joints[i - 1].T_next if i > 0 else 0.0
    t_after = joints[i + 1].T if i + 1 < len(joints) else 0.0
    room = min(a.t1 - a.t0 - a.num_lane_changes * params.lane_change_length - t_before,
               b.t1 - b.t0 - b.num_lane_changes * params.lane_change_length - t_after)

    def dev(T: float) -> float:
        try:
            return deviation(joint_turn(legs, joints, i, T, params.kappa_max, params.max_sharpness))
        except GeometryError:
            return math.inf

    best_T, best = joint.T, dev(joint.T)
    # a turn reaching much farther from the corner than the lanes' ends leaves them before the junction
    corner = a.point(a.t1, -1)
    reach = max(math.dist(corner, a.point(a.raw_end, -1)), math.dist(corner, b.point(b.raw_start, 0)))
    lo, hi = joint.T_min, max(min(room, _FIT_REACH * reach + params.turn_xc), joint.T)
    if 0.0 < lo < hi:
        grid = np.linspace(lo, hi, scan + 1)
        devs = [dev(float(T)) for T in grid]
        k = int(np.argmin(devs))
        if devs[k] < best:
            best_T, best = float(grid[k]), devs[k]
        # the minimum between the best value's neighbours (Brent's bounded search)
        found = minimize_scalar(dev, bounds=(float(grid[max(k - 1, 0)]), float(grid[min(k + 1, scan)])),
                                method="bounded", options={"xatol": _FIT_XATOL_M, "maxiter": steps})
        if found.fun < best:
            best_T, best = float(found.x), float(found.fun)
    joint.T = best_T
    return best


def split_turn(legs: list[Leg], joints: list[Joint], i: int) -> bool:
    """Replace the junction turn joints[i] (at the corner of the lanes' end lines) by a straight
    connector from the end of the incoming lane to the start of the outgoing one with a turn at
    each end (for corners that lie off the junction). Edits the lists in place; T not fitted.
    False when joints[i] is no junction turn between two road legs."""
    a, b, joint = legs[i], legs[i + 1], joints[i]
    if joint.kind != "turn" or a.road is None or b.road is None:
        return False
    A, B = a.point(a.raw_end, -1), b.point(b.raw_start, 0)
    u, length = _unit(B - A)
    if length < 2.0 * _COLLINEAR_M:
        return False
    c = Leg(A, u, None, (), (0.0,), 0.0, length, junction=joint.junction)
    a.t1, b.t0 = a.raw_end, b.raw_start
    d_a, d_b = _wrap(c.angle - a.angle), _wrap(b.angle - c.angle)
    legs.insert(i + 1, c)
    joints[i:i + 1] = [Joint("turn", d if abs(d) >= _COLLINEAR_RAD else 0.0, None, joint.junction) for d in (d_a, d_b)]
    return True

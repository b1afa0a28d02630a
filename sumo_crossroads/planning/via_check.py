"""Which junctions of a plan its path crosses far from the connection's internal lane (SUMO's
`via` lane): there SUMO maps the ego onto no lane, or onto a neighbour's, and its followers and
foes stop seeing it where it is. The planner plans those junctions again along the internal lane."""

from __future__ import annotations

import weakref

import numpy as np

from ..errors import PlanningError
from ..geometry.polyline import densified, project_to_polyline
from .corridor import internal_lanes
from .legs import connection, via_shape

_KINDS = ("turn", "s_curve")  # maneuvers through a junction (turnarounds have their own geometry)
_DS_M = 0.25
# beside a parallel internal lane (two lanes turning together) SUMO maps the front bumper onto the
# neighbour's lane once it is nearer that lane's centre, half a lane width away, and the front of
# a turning car swings up to about 1 m outside its path (2.3 m ahead of the guiding point at
# kappa 0.2 with the sideslip of Eq. 8): there the path keeps within this of its own lane [m]
PARALLEL_MAX_DEVIATION_M = 0.5
# the path comes no nearer a lane SUMO lets be driven beside the ego's (PlannerParams.
# near_lane_clearance_m: two bodies 1.8 m wide side by side and 0.3 m) than its own lane does, less
# this (game/A10KW: opposite left turns pass 2.05 m apart; the ego's turn ran 0.9 m off its lane
# towards the other and two cars turning there touched it, unseen by SUMO) [m]
NEAR_LANE_SLACK_M = 0.15
_NEAR_LANES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # network -> {(via lane, clearance): _near_lanes}


def connection_shape(network, jl) -> np.ndarray | None:
    """The centre lines of the connection's lanes end to end (`jl`: from_road, from_lane, to_road,
    to_lane): the lane before, the internal lane(s), the lane after; None where it has no
    internal lane."""
    try:
        via = via_shape(network, jl)
    except PlanningError:  # a degenerate internal lane (no length): nothing to follow
        return None
    if via is None or len(via) < 2:
        return None
    # the connection's lanes: a maneuver's ends may lie on the roads before and after
    before = np.asarray(network.edge(jl.from_road).getLane(jl.from_lane).getShape(), float)[:, :2]
    after = np.asarray(network.edge(jl.to_road).getLane(jl.to_lane).getShape(), float)[:, :2]
    return np.vstack([before, np.asarray(via, float), after])


def deviation(path, shape: np.ndarray, s_start: float, s_end: float, ds: float = _DS_M) -> float:
    """The largest distance [m] of the path from s_start to s_end (sampled every `ds` m) from the
    polyline `shape` (only its segments near the path are looked at)."""
    n = max(int((s_end - s_start) / ds), 2)
    x, y, _theta, _kappa = path.evaluate(np.linspace(s_start, s_end, n))
    points = np.column_stack([x, y])
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = float(np.hypot(*(hi - lo))) + 1.0
    near = _near(shape, lo - pad, hi + pad)
    d = float(project_to_polyline(points, near)[0].max()) if near is not None else np.inf
    # a segment left out is farther than pad from every point: the answer stands within pad
    return d if d <= pad else float(project_to_polyline(points, shape)[0].max())


def _near(shape: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """The run of `shape`'s vertices from its first to its last segment whose bounding box meets
    the box from lo to hi; None when none does."""
    a, b = shape[:-1], shape[1:]
    hit = np.flatnonzero(np.all((np.maximum(a, b) >= lo) & (np.minimum(a, b) <= hi), axis=1))
    return shape[hit[0]:hit[-1] + 2] if len(hit) else None


def deviation_from_internal_lane(network, path, maneuver) -> float | None:
    """The largest distance [m] of the path over `maneuver` (through a junction) from the
    connection's lanes (connection_shape); None where it has no internal lane."""
    shape = connection_shape(network, maneuver)
    return None if shape is None else deviation(path, shape, maneuver.s_start, maneuver.s_end)


def has_parallel_internal_lane(network, maneuver) -> bool:
    """Whether the connection's internal lane has a neighbour on its internal edge (lanes turning
    together, as a two-lane road's left turn into a two-lane road)."""
    c = connection(network, maneuver)
    if c is None or not c.getViaLaneID():
        return False
    return len(network.net.getLane(c.getViaLaneID()).getEdge().getLanes()) > 1


def _lanes_line(net, c) -> np.ndarray:
    """The centre line of connection c's internal lane(s) end to end."""
    return np.array([p[:2] for lane in internal_lanes(net, c) for p in lane.getShape()], float)


def near_lanes(network, maneuver, clearance_m: float) -> tuple[np.ndarray, ...]:
    """The centre lines of the other connections' internal lanes through the maneuver's junction
    that SUMO lets be driven at the same time as its connection (no foe of it, from another lane,
    onto another lane) and that come within `clearance_m` of its internal lane: two opposite left
    turns passing beside each other, say."""
    return _near_lanes(network, maneuver, clearance_m)[1]


def _near_lanes(network, maneuver, clearance_m: float) -> tuple[np.ndarray | None, tuple[np.ndarray, ...]]:
    """(the centre line of the connection's internal lane(s), `near_lanes`), worked out once per
    connection and clearance."""
    c = connection(network, maneuver)
    if c is None or not c.getViaLaneID():
        return None, ()
    cache = _NEAR_LANES.setdefault(network, {})
    key = (c.getViaLaneID(), clearance_m)
    if key in cache:
        return cache[key]
    node = c.getJunction()
    own = _lanes_line(network.net, c)
    me = node.getLinkIndex(c)
    out = []
    if me >= 0 and len(own) >= 2:
        own_points = densified(own, _DS_M)
        for edge in node.getIncoming():
            for conns in edge.getOutgoing().values():
                for o in conns:
                    if o is c or not o.getViaLaneID() or o.getFromLane() is c.getFromLane() or o.getToLane() is c.getToLane():
                        continue
                    if _may_be_foes(node, me, node.getLinkIndex(o)):
                        continue
                    line = _lanes_line(network.net, o)
                    if len(line) >= 2 and float(project_to_polyline(own_points, line)[0].min()) < clearance_m:
                        out.append(line)
    cache[key] = (own, tuple(out))
    return cache[key]


def _may_be_foes(node, i: int, j: int) -> bool:
    """Whether links i and j of the junction are foes by its right-of-way table, or that is not
    known (no entry for either)."""
    try:
        return i < 0 or j < 0 or node.areFoes(i, j) or node.areFoes(j, i)
    except (KeyError, IndexError):
        return True


def nearer_to_a_near_lane(network, path, maneuver, clearance_m: float) -> bool:
    """Whether the path over `maneuver` comes nearer a `near_lanes` lane than
    min(clearance_m, its own lane there - NEAR_LANE_SLACK_M): a car on that lane, which SUMO
    does not keep apart from the ego, would touch it."""
    if clearance_m <= 0.0:
        return False
    own, lines = _near_lanes(network, maneuver, clearance_m)
    if not lines:
        return False
    n = max(int((maneuver.s_end - maneuver.s_start) / _DS_M), 2)
    x, y, _theta, _kappa = path.evaluate(np.linspace(maneuver.s_start, maneuver.s_end, n))
    points = np.column_stack([x, y])
    _d, along = project_to_polyline(points, own)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(own, axis=0).T))])
    feet = np.column_stack([np.interp(along, cum, own[:, 0]), np.interp(along, cum, own[:, 1])])
    for line in lines:
        need = np.minimum(project_to_polyline(feet, line)[0] - NEAR_LANE_SLACK_M, clearance_m)
        if np.any(project_to_polyline(points, line)[0] < need):
            return True
    return False


def junctions_off_their_lanes(network, path, maneuvers, max_deviation_m: float, near_lane_clearance_m: float = 0.0
                              ) -> frozenset:
    """The junctions whose maneuver leaves its internal lane by more than max_deviation_m (by more
    than PARALLEL_MAX_DEVIATION_M beside a parallel internal lane), or comes nearer a lane SUMO
    lets be driven beside it than its own lane does (`nearer_to_a_near_lane`)."""
    out = set()
    for m in maneuvers:
        if m.kind in _KINDS and m.junction is not None and m.junction not in out:
            d = deviation_from_internal_lane(network, path, m)
            if d is None:
                continue
            if d > max_deviation_m or (d > PARALLEL_MAX_DEVIATION_M and has_parallel_internal_lane(network, m)) \
                    or nearer_to_a_near_lane(network, path, m, near_lane_clearance_m):
                out.add(m.junction)
    return frozenset(out)

"""Which junctions of a plan its path crosses far from the connection's internal lane (SUMO's
`via` lane): there SUMO maps the ego onto no lane, or onto a neighbour's, and its followers and
foes stop seeing it where it is. The planner plans those junctions again along the internal lane."""

from __future__ import annotations

import numpy as np

from ..errors import PlanningError
from ..geometry.polyline import project_to_polyline
from .legs import via_shape

_KINDS = ("turn", "s_curve")  # maneuvers through a junction (turnarounds have their own geometry)
_DS_M = 0.25
# beside a parallel internal lane (two lanes turning together) SUMO maps the front bumper onto the
# neighbour's lane once it is nearer that lane's centre, half a lane width away, and the front of
# a turning car swings up to about 1 m outside its path (2.3 m ahead of the guiding point at
# kappa 0.2 with the sideslip of Eq. 8): there the path keeps within this of its own lane [m]
PARALLEL_MAX_DEVIATION_M = 0.5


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
    conns = network.edge(maneuver.from_road).getOutgoing().get(network.edge(maneuver.to_road), [])
    c = next((c for c in conns if c.getFromLane().getIndex() == maneuver.from_lane
              and c.getToLane().getIndex() == maneuver.to_lane), None)
    if c is None or not c.getViaLaneID():
        return False
    return len(network.net.getLane(c.getViaLaneID()).getEdge().getLanes()) > 1


def junctions_off_their_lanes(network, path, maneuvers, max_deviation_m: float) -> frozenset:
    """The junctions whose maneuver leaves its internal lane by more than max_deviation_m (by more
    than PARALLEL_MAX_DEVIATION_M beside a parallel internal lane)."""
    out = set()
    for m in maneuvers:
        if m.kind in _KINDS and m.junction is not None and m.junction not in out:
            d = deviation_from_internal_lane(network, path, m)
            if d is None:
                continue
            if d > max_deviation_m or (d > PARALLEL_MAX_DEVIATION_M and has_parallel_internal_lane(network, m)):
                out.add(m.junction)
    return frozenset(out)

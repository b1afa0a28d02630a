"""Which junctions of a plan its path crosses far from the connection's internal lane (SUMO's
`via` lane): there SUMO maps the ego onto no lane, or onto a neighbour's, and its followers and
foes stop seeing it where it is. The planner plans those junctions again along the internal lane."""

from __future__ import annotations

import numpy as np

from ..geometry.polyline import project_to_polyline
from .legs import via_shape

_KINDS = ("turn", "s_curve")  # maneuvers through a junction (turnarounds have their own geometry)
_DS_M = 0.25


def deviation_from_internal_lane(network, path, maneuver) -> float | None:
    """The largest distance [m] of the path over `maneuver` (through a junction) from the
    connection's lanes (from lane, internal lane(s), to lane); None where it has no internal
    lane."""
    via = via_shape(network, maneuver)
    if via is None or len(via) < 2:
        return None
    # the connection's lanes: a maneuver's ends may lie on the roads before and after
    before = np.asarray(network.edge(maneuver.from_road).getLane(maneuver.from_lane).getShape(), float)[:, :2]
    after = np.asarray(network.edge(maneuver.to_road).getLane(maneuver.to_lane).getShape(), float)[:, :2]
    shape = np.vstack([before, np.asarray(via, float), after])
    n = max(int((maneuver.s_end - maneuver.s_start) / _DS_M), 2)
    x, y, _theta, _kappa = path.evaluate(np.linspace(maneuver.s_start, maneuver.s_end, n))
    return float(project_to_polyline(np.column_stack([x, y]), shape)[0].max())


def junctions_off_their_lanes(network, path, maneuvers, max_deviation_m: float) -> frozenset:
    """The junctions whose maneuver leaves its internal lane by more than max_deviation_m."""
    out = set()
    for m in maneuvers:
        if m.kind in _KINDS and m.junction is not None and m.junction not in out:
            d = deviation_from_internal_lane(network, path, m)
            if d is not None and d > max_deviation_m:
                out.add(m.junction)
    return frozenset(out)

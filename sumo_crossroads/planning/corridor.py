"""The corridor check: a planned path must stay on the lanes of its route's roads or inside the
junctions it crosses (their polygons and internal lanes). A lane's strip reaches MEDIAN_GAP_M / 2
beyond its edge, so that the painted gaps SUMO leaves between adjacent lanes are crossed."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path as _Polygon


CHECK_DS_M = 0.1  # corridor check spacing along a whole path, m (the spacing of plan.json and the sweep's checker)
_MARGIN_M = 0.002  # m beyond half a lane width (SUMO writes coordinates to 0.01 m)
MEDIAN_GAP_M = 0.11  # gaps this wide between lanes are crossed (SUMO often spaces 3.2 m lanes 3.3 m apart)
_LANE_MARGIN_M = 0.5 * MEDIAN_GAP_M  # m beyond half a lane width: adjacent lanes' strips touch across such a gap


def _near_polyline(points: np.ndarray, poly: np.ndarray, radius: float) -> np.ndarray:
    a, d = poly[:-1], np.diff(poly, axis=0)
    length2 = np.maximum((d**2).sum(axis=1), 1e-18)
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    gap = rel - t[..., None] * d[None]
    return ((gap**2).sum(axis=2) <= radius * radius).any(axis=1)


def internal_lanes(net, conn) -> list:
    """The internal lanes (sumolib Lanes) a connection drives through, in order: its via lane and
    the ones after it (a left turn with an internal waiting point has two: the first lane's own
    connection names the second as its via)."""
    out = []
    via = conn.getViaLaneID()
    while via and len(out) < 8:
        lane = net.getLane(via)
        out.append(lane)
        via = next((o.getViaLaneID() for o in lane.getOutgoing() if o.getViaLaneID()), "")
    return out


def corridor(network, roads, junctions) -> tuple[list, list]:
    """The corridor of `roads` and `junctions` (JunctionLanes): (junction polygons as (n, 2) arrays,
    lanes as (shape (n, 2), half width + margin)), junction polygons first."""
    net = network.net
    polygons = []
    lanes = [lane for name in roads for lane in network.edge(name).getLanes()]
    for j in junctions:
        shape = np.asarray(net.getNode(j.junction).getShape(), float)
        if len(shape) >= 3:
            polygons.append(shape[:, :2])
        edge_a, edge_b = network.edge(j.from_road), network.edge(j.to_road)
        lanes += [lane for c in edge_a.getOutgoing().get(edge_b, []) for lane in internal_lanes(net, c)]
    strips = [(np.asarray(lane.getShape(), float)[:, :2], 0.5 * lane.getWidth() + _LANE_MARGIN_M) for lane in lanes]
    return polygons, strips


def inside(corr: tuple[list, list], pts: np.ndarray) -> np.ndarray:
    """For each point (n, 2): inside a junction polygon of the corridor or within a lane's strip.
    The points are sorted by x once, so each shape tests only those within its bounding box."""
    polygons, strips = corr
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    order = np.argsort(x, kind="stable")
    xs = x[order]
    ok = np.zeros(len(pts), bool)

    def candidates(x0, y0, x1, y1) -> np.ndarray:
        idx = order[np.searchsorted(xs, x0, "left"):np.searchsorted(xs, x1, "right")]
        return idx[~ok[idx] & (y[idx] >= y0) & (y[idx] <= y1)]

    for shape in polygons:
        (x0, y0), (x1, y1) = shape.min(axis=0) - _MARGIN_M, shape.max(axis=0) + _MARGIN_M
        idx = candidates(x0, y0, x1, y1)
        if len(idx):
            poly = _Polygon(shape)
            q = pts[idx]
            ok[idx] = poly.contains_points(q, radius=_MARGIN_M) | poly.contains_points(q, radius=-_MARGIN_M)
    for shape, r in strips:
        (x0, y0), (x1, y1) = shape.min(axis=0) - r, shape.max(axis=0) + r
        idx = candidates(x0, y0, x1, y1)
        if len(idx):
            ok[idx] = _near_polyline(pts[idx], shape, r)
    return ok


def off_corridor(corr: tuple[list, list], path, ds: float = CHECK_DS_M) -> np.ndarray:
    """Arc lengths (every `ds` m) where `path` is neither within half a lane width of a lane of
    the corridor's roads nor inside one of its junctions (polygon or internal lane)."""
    s, x, y, _, _ = path.sample(ds)
    return s[~inside(corr, np.c_[x, y])]


def leaves_message(plan, bad: np.ndarray) -> str:
    near = next((m for m in plan.maneuvers if m.s_start <= bad[0] <= m.s_end), None)
    where = ""
    if near is not None:
        where = f" in the {near.kind} " + (f"on road {near.road}" if near.road else f"through junction {near.junction}")
    return (f"the path leaves the lanes of its roads and junctions at s = {bad[0]:.1f} m{where} "
            f"({len(bad)} of its points, checked every {CHECK_DS_M} m)")

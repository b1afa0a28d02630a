"""Properties every planned path must have (shared by the planning tests)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.path import Path as MplPath

KAPPA_TOL = 1e-9
END_STUB_M = 3.0  # a path may end at the destination lane's last bend, at most this far before the lane's end
LANE_TOL_M = 0.06  # beyond half a lane's width: a painted median of 0.1 m (+ SUMO's 0.01 m rounding) is crossed


def _polyline(lane) -> np.ndarray:
    return np.asarray(lane.getShape(), float)[:, :2]


def distance_to_polyline(points: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each point to the polyline and the direction (rad) of the nearest segment."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    length2 = np.maximum((d**2).sum(axis=1), 1e-18)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip((rel * d[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    near = a[None] + t[..., None] * d[None]
    dist = np.hypot(*(points[:, None, :] - near).transpose(2, 0, 1))
    k = np.argmin(dist, axis=1)
    return dist[np.arange(len(points)), k], np.arctan2(d[k, 1], d[k, 0])


def start_heading_error(poly: np.ndarray, point: np.ndarray, theta: float, within: float = 1.0) -> float:
    """|theta - lane direction| (rad) at the polyline's point nearest `point`, where the lane's
    direction is any within the range of its segments' directions over the next `within` m
    (SUMO leaves few-centimetre stubs a few degrees off at lane ends, which a path may follow or not)."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    cum = np.r_[0.0, np.cumsum(seg)]
    a, d = poly[:-1], np.diff(poly, axis=0)
    t = np.clip(((point - a) * d).sum(axis=1) / np.maximum(seg**2, 1e-18), 0.0, 1.0)
    k = int(np.argmin(np.hypot(*(a + t[:, None] * d - point).T)))
    s0 = min(cum[k] + t[k] * seg[k], cum[-1] - within)
    near = (cum[1:] > s0) & (cum[:-1] < s0 + within)
    near[k] = True
    diff = np.remainder(theta - np.arctan2(d[near, 1], d[near, 0]) + math.pi, 2 * math.pi) - math.pi
    return 0.0 if diff.min() <= 0.0 <= diff.max() else float(np.abs(diff).min())


def check_plan(network, plan, heading_tol: float = 1e-9, on_lane_tol: float = 1e-6) -> None:
    """Assert the planned path's properties: curvature bounded and continuous, starts on the
    departure lane, ends at the end of a lane of the destination road, stays on the route's lanes
    or in its junctions, heading along the lane on straight parts."""
    net, path, params = network.net, plan.path, plan.params
    prims = path.primitives
    # curvature: bounded, zero at both ends, continuous at every joint
    kappas = [(p.kappa_start, p.kappa_end) for p in prims]
    assert max(max(abs(a), abs(b)) for a, b in kappas) <= params.kappa_max + KAPPA_TOL
    assert abs(kappas[0][0]) <= KAPPA_TOL and abs(kappas[-1][1]) <= KAPPA_TOL
    jumps = [abs(kappas[i][1] - kappas[i + 1][0]) for i in range(len(kappas) - 1)]
    assert max(jumps, default=0.0) <= KAPPA_TOL, max(jumps)
    s, x, y, theta, kappa = path.sample(0.1)
    assert np.abs(kappa).max() <= params.kappa_max + KAPPA_TOL
    gear = path.gear_at(s) if hasattr(path, "gear_at") else None
    check_integrals(s, x, y, theta, kappa, params.max_sharpness, gear)
    # position and heading continuous between samples (no jumps): steps of about ds
    steps = np.hypot(np.diff(x), np.diff(y))
    assert np.all(steps <= np.diff(s) + 1e-9) and np.all(steps >= 0.99 * np.diff(s) - 1e-9)
    assert np.abs(np.diff(theta)).max() <= params.kappa_max * 0.1 + 1e-9
    # ends: on the departure lane, at the end of a lane of the destination road
    roads = plan.route.roads
    first = network.edge(roads[0]).getLane(plan.lane_plan.roads[0].entry_lane)
    start = np.array([[x[0], y[0]]])
    dist, _ = distance_to_polyline(start, _polyline(first))
    assert dist[0] <= on_lane_tol, dist
    err = start_heading_error(_polyline(first), start[0], theta[0])
    assert err <= max(heading_tol, 1e-9), (theta[0], err)
    last_lanes = network.edge(roads[-1]).getLanes()
    end = np.array([x[-1], y[-1]])
    at_end = min(math.dist(end, _polyline(lane)[-1]) for lane in last_lanes)
    if at_end > on_lane_tol:  # ended at the destination lane's last bend: on the lane, a short stub before its end
        on = min(distance_to_polyline(end[None], _polyline(lane))[0][0] for lane in last_lanes)
        assert on <= on_lane_tol and at_end <= END_STUB_M, (at_end, on)
    # every sample on a lane of the route's roads (within half a width) or inside a junction crossed
    pts = np.c_[x, y]
    inside = np.zeros(len(pts), bool)
    for name in roads:
        for lane in network.edge(name).getLanes():
            d, _ = distance_to_polyline(pts, _polyline(lane))
            inside |= d <= 0.5 * lane.getWidth() + LANE_TOL_M
    for j in plan.lane_plan.junctions:
        node = net.getNode(j.junction)
        shape = np.asarray(node.getShape(), float)[:, :2]
        if len(shape) >= 3:
            ring = np.vstack([shape, shape[:1]])  # inside (even-odd), or within 5 cm of the boundary
            inside |= MplPath(shape).contains_points(pts) | (distance_to_polyline(pts, ring)[0] <= 0.05)
        for conn in network.edge(j.from_road).getOutgoing().get(
                network.edge(j.to_road), []):
            via = conn.getViaLaneID()
            while via:  # every internal lane of the connection (a left turn's waiting point splits it)
                lane = net.getLane(via)
                d, _ = distance_to_polyline(pts, _polyline(lane))
                inside |= d <= 0.5 * lane.getWidth() + 0.05
                via = next((o.getViaLaneID() for o in lane.getOutgoing() if o.getViaLaneID()), "")
    assert inside.all(), f"samples off the route's lanes and junctions at s = {s[~inside][:5]} ..."
    # straight parts on a road: heading along the driven lane where the lane is straight
    for m in plan.maneuvers:
        if m.kind != "straight" or m.road is None or m.s_end - m.s_start < 0.5:
            continue
        lane = network.edge(m.road).getLane(m.from_lane)
        sel = (s > m.s_start + 0.05) & (s < m.s_end - 0.05)
        err = heading_error(pts[sel], theta[sel], _polyline(lane), 0.5 * lane.getWidth())
        assert np.all(err <= heading_tol), (m, err.max())


def check_integrals(s, x, y, theta, kappa, max_sharpness: float, gear=None) -> None:
    """Assert, from samples alone (independently of how the path was built): curvature changes
    at most max_sharpness per metre between samples (no curvature step); the heading agrees with
    the integrated curvature (trapezoids) and each step's displacement with the heading at its
    middle (times the gear: +1 forward, -1 reverse; a cusp sample may have either gear on each side)."""
    ds = np.diff(s)
    dk = np.abs(np.diff(kappa))
    assert np.all(dk <= max_sharpness * ds * (1 + 1e-6) + 1e-9), (
        f"curvature step at s = {s[np.argmax(dk - max_sharpness * ds)]:.2f} m: "
        f"{np.max(dk / np.maximum(ds, 1e-12)):.4g} 1/m^2 > {max_sharpness}")
    dtheta = np.diff(np.unwrap(theta))
    trapezoid = 0.5 * (kappa[1:] + kappa[:-1]) * ds
    assert np.all(np.abs(dtheta - trapezoid) <= max_sharpness * ds**2 / 4 + 1e-9), "heading disagrees with curvature"
    g = np.ones(len(ds)) if gear is None else np.asarray(gear, float)[1:]
    mid = np.unwrap(theta)[:-1] + 0.5 * dtheta
    gap = np.hypot(np.diff(x) - g * ds * np.cos(mid), np.diff(y) - g * ds * np.sin(mid))
    # the chord of a step differs from ds e^(i theta_mid) by about ds^3 (kappa^2 + sigma) / 24
    tol = ds**3 * (np.max(np.abs(kappa)) ** 2 + max_sharpness) / 12 + 1e-7
    assert np.all(gap <= tol), f"position disagrees with heading at s = {s[np.argmax(gap - tol)]:.2f} m"


def heading_error(points, theta, poly, radius) -> np.ndarray:
    """|theta - lane direction| (rad) at the points within `radius` of a straight part of the lane:
    a segment of its shape at least 5 m long, more than 1 m from the segment's ends (shorter pieces
    of a real lane's shape are bends, smoothed or merged into their neighbours' corners)."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    a, d = poly[:-1], np.diff(poly, axis=0)
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(axis=2) / np.maximum(seg**2, 1e-18)[None], 0.0, 1.0)
    dist = np.hypot(*(rel - t[..., None] * d[None]).transpose(2, 0, 1))
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    along = t[rows, k] * seg[k]
    straight = (seg[k] >= 5.0) & (along > 1.0) & (along < seg[k] - 1.0) & (dist[rows, k] <= radius)
    direction = np.arctan2(d[k, 1], d[k, 0])
    err = np.abs(np.remainder(theta - direction + math.pi, 2 * math.pi) - math.pi)
    return err[straight]

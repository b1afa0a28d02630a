"""Which SUMO lane (internal lanes of junctions included) the ego's front bumper is on at every
progress s of its planned path: a `LaneTrack`. The ego departs by it and finds the turnarounds of
its route by it; the safety layer checks lane-change gaps and the reversing watch the lanes behind
a reverse by it. SUMO maps the ego by moveToXY on its own: a lane hint there only picks among the
lanes of the edge SUMO matched (under the sublane model only one within half a lane width of the
point, the one SUMO picks anyway) and is not used on internal lanes; so sim.ego limits the route
SUMO holds and the planner keeps turns near their internal lanes instead."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..geometry.polyline import project_to_polyline

SAMPLE_DS_M = 0.5  # path sampling for the assignment [m]
NEAR_M = 25.0  # [m] a lane this far from the front bumper is not the one it is on: its distance is not computed


@dataclass(frozen=True)
class LaneTrack:
    """`s_start[i]` [m] (ascending, s_start[0] = 0): from there on the front bumper is on lane
    `lane_ids[i]` (edge `edge_ids[i]`, lane index `lane_indices[i]`)."""

    s_start: np.ndarray
    lane_ids: tuple[str, ...]
    edge_ids: tuple[str, ...]
    lane_indices: tuple[int, ...]
    sample_s: np.ndarray  # the samples' progress [m] and the front bumper's SUMO lane position
    sample_lane_pos: np.ndarray  # [m] on the lane of its run

    def lane_pos(self, s: float) -> float:
        """The front bumper's position [m] on its lane at progress s: linear between the samples
        of its run (the run that holds s), extrapolated from its last two beyond its last sample
        (before the next run's first: that one is on another lane)."""
        ss, pos = self.sample_s, self.sample_lane_pos
        j = min(max(int(np.searchsorted(ss, s, side="right")) - 1, 0), len(ss) - 1)  # ss[j] <= s
        i = self.index_at(s)
        end = self.s_start[i + 1] if i + 1 < len(self.s_start) else math.inf
        if j + 1 < len(ss) and ss[j + 1] < end:
            k = j  # s between two samples of its run
        elif j > 0 and ss[j - 1] >= self.s_start[i]:
            k = j - 1  # beyond its run's last sample
        else:
            return float(pos[j])  # a run of one sample
        rate = (pos[k + 1] - pos[k]) / (ss[k + 1] - ss[k])
        return float(pos[k] + rate * (s - ss[k]))

    @cached_property
    def lanes(self) -> frozenset[str]:
        """The lanes of the track, as a set (membership tests)."""
        return frozenset(self.lane_ids)

    def index_at(self, s: float, hint: int = 0) -> int:
        """Index of the run that holds progress s; `hint` (the last index) makes it O(1) for a
        forward-moving ego."""
        starts = self.s_start
        i = min(max(hint, 0), len(starts) - 1)
        if s < starts[i]:
            return int(np.searchsorted(starts, s, side="right")) - 1 if s >= starts[0] else 0
        n = len(starts)
        while i + 1 < n and starts[i + 1] <= s:
            i += 1
        return i

    def at(self, s: float) -> tuple[str, int]:
        """(edge id, lane index) at progress s."""
        i = self.index_at(s)
        return self.edge_ids[i], self.lane_indices[i]


def _junction_steps(net, edge_a, edge_b, from_lanes: Sequence[int] | None) -> list[list]:
    """The internal lanes from edge_a to edge_b, step by step (a left turn with an internal
    waiting point has two): step j holds the j-th internal lane of every connection used."""
    steps: list[list] = []
    for conns in (edge_a.getOutgoing().get(edge_b, []),):
        for conn in conns:
            if from_lanes is not None and conn.getFromLane().getIndex() not in from_lanes:
                continue
            via = conn.getViaLaneID()
            j = 0
            while via:
                lane = net.getLane(via)
                if len(steps) <= j:
                    steps.append([])
                if lane not in steps[j]:
                    steps[j].append(lane)
                j += 1
                nxt = [c.getViaLaneID() for cs in lane.getEdge().getOutgoing().values() for c in cs
                       if c.getFromLane() == lane and c.getViaLaneID()]
                via = nxt[0] if nxt else ""
    return steps


def lane_track(net, edges: Sequence[str], path, front_offset_m: float,
               exit_lanes: Sequence[int] | None = None, ds: float = SAMPLE_DS_M) -> LaneTrack:
    """The LaneTrack of `path` (a geometry Path) driven along the SUMO route `edges` on the
    sumolib Net `net` (read with internal edges). The front bumper (front_offset_m ahead of the
    guiding point along the path's tangent) is assigned to the sequence normal edge, internal
    lane(s) of the junction, next edge, ... so that the sequence never runs backwards and the
    summed distance to the assigned lanes is least (a dynamic programme over the samples).
    `exit_lanes[i]`, when given, is the lane the plan leaves edge i on (its junction's
    connections are then the ones from that lane)."""
    segments: list[list] = []  # each a list of candidate sumolib lanes
    for i, edge_id in enumerate(edges):
        edge = net.getEdge(edge_id)
        segments.append([ln for ln in edge.getLanes() if ln.allows("passenger")] or list(edge.getLanes()))
        if i + 1 < len(edges):
            nxt = net.getEdge(edges[i + 1])
            lanes = None if exit_lanes is None else (exit_lanes[i],)
            steps = _junction_steps(net, edge, nxt, lanes) or (_junction_steps(net, edge, nxt, None) if lanes else [])
            segments.extend(steps)
    s = np.arange(0.0, path.length + 1e-9, ds)
    if s[-1] < path.length:
        s = np.append(s, path.length)
    x, y, theta, _kappa = path.evaluate(s)
    points = np.column_stack([x + front_offset_m * np.cos(theta), y + front_offset_m * np.sin(theta)])
    dist, best_lane = _distances(segments, points, NEAR_M)
    assign = _monotone_assignment(dist)
    if assign is None:  # a sample beyond NEAR_M of every lane: all distances, the whole programme
        dist, best_lane = _distances(segments, points, math.inf)
        assign = _monotone_assignment(dist)
    n = len(s)
    lanes_at = [segments[assign[j]][best_lane[assign[j], j]] for j in range(n)]
    starts, lane_ids, edge_ids, indices, first = [], [], [], [], []
    for j, lane in enumerate(lanes_at):
        if not lane_ids or lane.getID() != lane_ids[-1]:
            starts.append(0.0 if j == 0 else s[j])
            lane_ids.append(lane.getID())
            edge_ids.append(lane.getEdge().getID())
            indices.append(lane.getIndex())
            first.append(j)
    lane_pos = np.empty(n)
    for k, j0 in enumerate(first):  # each run's samples on its lane at once
        j1 = first[k + 1] if k + 1 < len(first) else n
        lane_pos[j0:j1] = _lane_positions(points[j0:j1], lanes_at[j0])
    return LaneTrack(np.asarray(starts), tuple(lane_ids), tuple(edge_ids), tuple(indices), s, lane_pos)


def _lane_positions(points: np.ndarray, lane) -> np.ndarray:
    """SUMO's lane positions of `points` on a sumolib lane (the offset of the nearest point of its
    shape, scaled to the lane's length as SUMO does)."""
    shape = np.asarray(lane.getShape(), float)[:, :2]
    total = float(np.hypot(*np.diff(shape, axis=0).T).sum())
    offset = project_to_polyline(points, shape)[1]
    return offset * (lane.getLength() / total) if total > 0 else np.zeros(len(points))


def _distances(segments: list[list], points: np.ndarray, near_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(dist, best_lane), segments x samples: the distance of each point to the nearest lane of
    each segment and that lane's index in it; inf (and 0) for points farther than near_m from the
    segment's lanes' bounding box, whose distances are not computed."""
    k_count, n = len(segments), len(points)
    dist = np.full((k_count, n), math.inf)
    best_lane = np.zeros((k_count, n), dtype=int)
    for k, lanes in enumerate(segments):
        shapes = [np.asarray(ln.getShape(), float)[:, :2] for ln in lanes]
        if math.isfinite(near_m):
            corners = np.vstack(shapes)
            lo, hi = corners.min(axis=0) - near_m, corners.max(axis=0) + near_m
            idx = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
            if idx.size == 0:
                continue
        else:
            idx = slice(None)
        d = np.stack([project_to_polyline(points[idx], shape)[0] for shape in shapes])
        best_lane[k, idx] = d.argmin(axis=0)
        dist[k, idx] = d.min(axis=0)
    return dist, best_lane


def _monotone_assignment(dist: np.ndarray) -> list[int] | None:
    """The segment k_j of each sample j (dist: segments x samples, inf where not computed),
    starting on segment 0 and never going back, with the least summed distance: cost_j[k] =
    dist[k, j] + min over k' <= k of cost_(j-1)[k'] (the earliest k' on ties), then back from
    the least final cost. Each sample's segments are those from its first to its last finite
    distance (a few along a route); None when a sample has none, or no assignment is finite.
    On Python floats: numpy's per-call cost would be the larger part."""
    k_count, n = dist.shape
    finite = np.isfinite(dist)
    if not finite[0, 0] or not finite.any(axis=0).all():
        return None
    first = finite.argmax(axis=0)
    last = k_count - 1 - finite[::-1].argmax(axis=0)
    width = last - first + 1
    starts = np.concatenate(([0], np.cumsum(width)))
    rows = np.arange(starts[-1]) - np.repeat(starts[:-1] - first, width)
    band = dist[rows, np.repeat(np.arange(n), width)].tolist()  # each sample's window, in turn
    first, last, starts = first.tolist(), last.tolist(), starts.tolist()
    inf = math.inf
    a0 = first[0]
    cost = [c + (1e9 if k > 0 else 0.0) for k, c in enumerate(band[:width[0]], start=a0)]  # start on the first edge
    prev_a, back = a0, [None]
    for j in range(1, n):
        a, b = first[j], last[j]
        prev_b = prev_a + len(cost) - 1
        best, arg = inf, a
        for k in range(prev_a, min(a, prev_b + 1)):  # the previous window before this one's
            if cost[k - prev_a] < best:
                best, arg = cost[k - prev_a], k
        new, args = [], []
        for i, k in enumerate(range(a, b + 1)):
            if prev_a <= k <= prev_b:
                c = cost[k - prev_a]
                if c < best:
                    best, arg = c, k
            new.append(best + band[starts[j] + i])
            args.append(arg)
        back.append((a, args))
        cost, prev_a = new, a
    least = min(cost)
    if not math.isfinite(least):
        return None
    k = prev_a + cost.index(least)
    assign = [0] * n
    for j in range(n - 1, 0, -1):
        assign[j] = k
        a, args = back[j]
        k = args[k - a]
    assign[0] = k
    return assign


def plan_lane_track(p, network, front_offset_m: float) -> LaneTrack:
    """The LaneTrack of a planning.Plan on its RoadNetwork, for a front bumper front_offset_m
    ahead of the path's point (the driver's `path_front_offset_m`)."""
    return lane_track(network.net, p.edges, p.path, float(front_offset_m),
                      [r.exit_lane for r in p.lane_plan.roads])

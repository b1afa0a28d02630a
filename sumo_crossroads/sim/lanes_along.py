"""Which SUMO lane (internal lanes of junctions included) the ego's front bumper is on at every
progress s of its planned path: a `LaneTrack`. The ego departs by it and finds the turnarounds of
its route by it; the safety layer checks lane-change gaps and the reversing watch the lanes behind
a reverse by it. SUMO maps the ego by moveToXY on its own: a lane hint there only picks among the
lanes of the edge SUMO matched (under the sublane model only one within half a lane width of the
point, the one SUMO picks anyway) and is not used on internal lanes; so sim.ego limits the route
SUMO holds and the planner keeps turns near their internal lanes instead."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..geometry.polyline import project_to_polyline

SAMPLE_DS_M = 0.5  # path sampling for the assignment [m]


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
        """The front bumper's position [m] on its lane at progress s (linear between samples of
        the same run)."""
        return float(np.interp(s, self.sample_s, self.sample_lane_pos))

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
    k_count, n = len(segments), len(s)
    dist = np.empty((k_count, n))
    best_lane = np.empty((k_count, n), dtype=int)
    for k, lanes in enumerate(segments):
        d = np.stack([project_to_polyline(points, ln.getShape())[0] for ln in lanes])
        best_lane[k] = d.argmin(axis=0)
        dist[k] = d.min(axis=0)
    # monotone assignment: cost[k] = dist[k, n] + min over k' <= k of the previous cost
    cost = dist[:, 0].copy()
    cost[1:] += 1e9  # start on the first edge
    back = np.empty((n, k_count), dtype=int)
    back[0] = np.arange(k_count)
    for j in range(1, n):
        prefix_arg = _prefix_argmin(cost)
        back[j] = prefix_arg
        cost = cost[prefix_arg] + dist[:, j]
    k = int(cost.argmin())
    assign = np.empty(n, dtype=int)
    for j in range(n - 1, -1, -1):
        assign[j] = k
        k = back[j][k] if j > 0 else k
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


def _prefix_argmin(values: np.ndarray) -> np.ndarray:
    """For each k the index of the least of values[:k + 1] (the earliest on ties)."""
    running = np.minimum.accumulate(values)
    # the first position where the running minimum was reached
    is_new = np.concatenate(([True], running[1:] < running[:-1]))
    positions = np.where(is_new, np.arange(len(values)), 0)
    return np.maximum.accumulate(positions)


def plan_lane_track(p, network, front_offset_m: float) -> LaneTrack:
    """The LaneTrack of a planning.Plan on its RoadNetwork, for a front bumper front_offset_m
    ahead of the path's point (the driver's `path_front_offset_m`)."""
    return lane_track(network.net, p.edges, p.path, float(front_offset_m),
                      [r.exit_lane for r in p.lane_plan.roads])

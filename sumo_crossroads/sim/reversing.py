"""Looking behind before and while reversing (the reverse pieces of a multi-point turn).

SUMO's vehicles expect their leaders to move forward: a follower that came up behind the ego at a
dead end, or drew near while SUMO mapped the turning ego onto the road back, is hit when the ego
reverses. So, as a driver looks over the shoulder, the ego does not start a reverse piece, and
stops on one, while another vehicle's body is within reach of the area its body still has to
sweep: its rear bumper's positions over the rest of the piece, widened by half of both widths, a
margin, and the distance a vehicle moving towards that area covers before the ego is done."""

from __future__ import annotations

import math

import numpy as np

from .sumo import internal_lane_junction, traci_errors

REVERSE_MARGIN_M = 1.0  # kept clear between the ego's swept area and any other body [m]
LOOK_AHEAD_M = 3.0  # from this far before a cusp into a reverse piece the ego looks behind [m]
REVERSE_SPEED_MPS = 2.0  # for the time the rest of a reverse piece takes [m/s]
_SAMPLE_DS_M = 0.25
_LANE_REACH_M = 30.0  # lanes of the lane track this far around a reverse piece hold the vehicles to check [m]


class ReverseWatch:
    """The reverse pieces of a driver's path (a geometry GearedPath; nothing for a plain Path) and
    the vehicles within reach of what is left of the current one. `front_offset_m` is from the
    path's point to the front bumper, `length_m` and `width_m` the ego's body; `lane_track` (a
    LaneTrack of the path) names the lanes to look at (without it, every vehicle)."""

    def __init__(self, sim, veh_id: str, path, front_offset_m: float, length_m: float, width_m: float,
                 lane_track=None):
        self.sim = sim
        self.veh_id = veh_id
        self.width_m = float(width_m)
        # each body is a capsule: a centre segment inset by half the width from the bumpers, and
        # that radius around it; the ego's rear end of it at each point of its reverse pieces
        rear = float(length_m) - float(front_offset_m) - 0.5 * self.width_m
        self.spans: list[tuple[float, float, np.ndarray, np.ndarray, tuple[str, ...]]] = []
        pieces = getattr(path, "pieces", None)
        if not pieces:
            return
        s0 = 0.0
        for piece, gear in pieces:
            s1 = s0 + float(piece.length)
            if gear < 0:
                s = np.linspace(s0, s1, max(int((s1 - s0) / _SAMPLE_DS_M), 1) + 1)
                x, y, theta, _kappa = path.evaluate(s)  # the vehicle's heading
                points = np.column_stack([x - rear * np.cos(theta), y - rear * np.sin(theta)])
                self.spans.append((s0, s1, s, points, self._lanes(lane_track, s0, s1)))
            s0 = s1

    def _lanes(self, track, s0: float, s1: float) -> tuple[str, ...]:
        """The lanes whose vehicles are checked for a reverse piece from s0 to s1: the lane
        track's within _LANE_REACH_M, and every lane into each junction among them with the
        junction's internal lanes (a multi-point turn across a junction sweeps beyond SUMO's
        lanes, where crossing traffic does not yield: a car crossing the junction drove into the
        reversing ego on game/bs3d)."""
        if track is None:
            return ()
        sim = self.sim
        lo = track.index_at(max(s0 - _LANE_REACH_M, 0.0))
        hi = track.index_at(s1 + _LANE_REACH_M)
        lanes = dict.fromkeys(track.lane_ids[lo:hi + 1])
        junctions = dict.fromkeys(
            internal_lane_junction(lane) if lane.startswith(":") else sim.edge.getToJunction(edge)
            for lane, edge in zip(track.lane_ids[lo:hi + 1], track.edge_ids[lo:hi + 1]))
        for junction in junctions:
            try:
                incoming = sim.junction.getIncomingEdges(junction)
            except traci_errors(sim):
                continue
            for edge in incoming:
                for i in range(sim.edge.getLaneNumber(edge)):
                    lane = f"{edge}_{i}"
                    lanes[lane] = None
                    for link in sim.lane.getLinks(lane):
                        if link[4]:  # its internal lane
                            lanes[link[4]] = None
        return tuple(lanes)

    def span_at(self, s: float):
        """The reverse piece being driven at progress s, or the one whose cusp is within
        LOOK_AHEAD_M ahead; None elsewhere."""
        for span in self.spans:
            if span[0] - LOOK_AHEAD_M <= s < span[1]:
                return span
        return None

    def blocker(self, s: float, span=None) -> str | None:
        """The id of a vehicle within reach of the area the ego's body still sweeps reversing
        from progress s (see the module doc), or None; `span` is span_at(s) when the caller has it."""
        if span is None:
            span = self.span_at(s)
        if span is None:
            return None
        s0, s1, ss, points, lanes = span
        rest = points[ss >= max(s, s0) - _SAMPLE_DS_M]
        if not len(rest):
            return None
        sim, vehicle = self.sim, self.sim.vehicle
        if lanes:
            others = {v for lane in lanes for v in sim.lane.getLastStepVehicleIDs(lane)}
        else:
            others = set(vehicle.getIDList())
        others.discard(self.veh_id)
        t_rest = (s1 - max(s, s0)) / REVERSE_SPEED_MPS
        for other in sorted(others):
            fx, fy = vehicle.getPosition(other)
            heading = math.radians(90.0 - vehicle.getAngle(other))
            hx, hy = math.cos(heading), math.sin(heading)
            length, width = vehicle.getLength(other), vehicle.getWidth(other)
            t = np.linspace(min(0.5 * width, 0.5 * length), max(length - 0.5 * width, 0.5 * length), 5)
            body = np.column_stack([fx - t * hx, fy - t * hy])  # its capsule's centre segment
            d = np.hypot(rest[:, None, 0] - body[None, :, 0], rest[:, None, 1] - body[None, :, 1])
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            gap = float(d[i, j]) - 0.5 * (self.width_m + width) - REVERSE_MARGIN_M
            if gap <= 0.0:
                return other
            towards = (rest[i] - body[j]) / max(float(d[i, j]), 1e-9)
            closing = vehicle.getSpeed(other) * max(float(towards[0] * hx + towards[1] * hy), 0.0)
            if closing * t_rest >= gap:
                return other
        return None

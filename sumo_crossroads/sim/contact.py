"""Body contacts of the ego that SUMO's collision check does not see.

SUMO checks collisions between vehicles on one lane and, with --collision.check-junctions,
between vehicles on internal lanes that are foes of each other. The internal lanes of an
unregulated junction are no foes, so a car driving through the ego there is no collision to SUMO.
`BodyContacts` looks at the junction the ego is in (and the one its back is still in) each step:
the ego's body and those of the vehicles on that junction's internal lanes as rectangles (SUMO's
front-bumper position, heading, and vType length and width), and records every overlap.
"""

from __future__ import annotations

import math

import numpy as np

from .sumo import internal_lane_junction

# a vehicle whose front is farther than this from the ego's cannot touch it (no vehicle is longer) [m]
_NEAR_M = 30.0
# a vehicle beside a place to insert at, in line neither way, keeps at least this far from it [m]
_PLACE_CLEAR_M = 0.3


def body_corners(x: float, y: float, angle_deg: float, length_m: float, width_m: float) -> np.ndarray:
    """The corners (4 x 2) of a vehicle's body: front bumper centre (x, y), SUMO's angle (degrees
    clockwise from north), length and width."""
    h = math.radians(90.0 - angle_deg)
    d = np.array([math.cos(h), math.sin(h)])
    n = 0.5 * width_m * np.array([-d[1], d[0]])
    front = np.array([x, y])
    back = front - length_m * d
    return np.array([front + n, front - n, back - n, back + n])


def separation_m(a: np.ndarray, b: np.ndarray) -> float:
    """The largest gap [m] between the projections of convex polygons a and b (N x 2, M x 2, in
    order) on their edges' normals (the separating-axis test): > 0 apart (a lower bound of their
    distance), <= 0 overlapping (minus the least depth to push them apart along those axes)."""
    best = -math.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        axes = np.column_stack([-edges[:, 1], edges[:, 0]]) / np.hypot(edges[:, 0], edges[:, 1])[:, None]
        pa, pb = a @ axes.T, b @ axes.T
        best = max(best, float(np.max(np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0)))))
    return best


class BodyContacts:
    """Each `check(t, lane, lane_pos)` (the ego's SUMO lane and position after the step at time t)
    looks for overlaps of the ego's body with the vehicles on the internal lanes of the junction
    the ego is in, or left less than its length ago; `contacts` holds one record per contact (a
    foe touching the ego over consecutive steps is one): time, foe, the ego's lane and the foe's,
    and the deepest overlap (depth_m, along the separating axes). `internal_lanes(junction)`
    names a junction's internal lanes."""

    def __init__(self, sim, veh_id: str, length_m: float, width_m: float, internal_lanes):
        self.sim = sim
        self.veh_id = veh_id
        self.length_m = length_m
        self.width_m = width_m
        self.internal_lanes = internal_lanes
        self.contacts: list[dict] = []
        self._junction = ""  # the junction the ego is in or its back may still be in
        self._left_at = None  # the ego's lane position on the lane after it, when it left it
        self._touching: dict[str, dict] = {}  # foe -> its open contact record
        self._bodies: dict[str, tuple[float, float]] = {}  # vehicle -> (length, width) of its vType

    def check(self, t: float, lane: str, lane_pos: float, front_xy: tuple[float, float] | None = None,
              angle_deg: float | None = None, anywhere: bool = False) -> None:
        """Record the contacts of the ego's body, its front bumper at `front_xy` heading
        `angle_deg` (SUMO's position and angle of it when not given), with the vehicles on the
        internal lanes of the junction it is in or its back may still be in (`lane`, `lane_pos`:
        the lane it is on and its position there); `anywhere`: with every vehicle near it, on
        any lane (SUMO's collision check does not see the ego where its picture of it is not the
        ego's body: sim.ego holds it at the line through a multi-point turn)."""
        if anywhere:
            self._junction, self._left_at = "", None
            self._record(t, lane, ((other, None) for other in self.sim.vehicle.getIDList()), front_xy, angle_deg)
            return
        if lane.startswith(":"):
            self._junction, self._left_at = internal_lane_junction(lane), None
        elif self._junction:
            if self._left_at is None:
                self._left_at = lane_pos
            if lane_pos - self._left_at > self.length_m:
                self._junction = ""
        if not self._junction:
            if self._touching:
                self._touching = {}
            return
        on_lane = self.sim.lane.getLastStepVehicleIDs
        self._record(t, lane, ((other, inner) for inner in self.internal_lanes(self._junction) for other in on_lane(inner)),
                     front_xy, angle_deg)

    def _record(self, t: float, lane: str, candidates, front_xy, angle_deg) -> None:
        """`check`'s contacts with the vehicles `candidates` names, (vehicle, its lane or None
        to ask SUMO)."""
        vehicle = self.sim.vehicle
        ego = here = None
        touching: dict[str, dict] = {}
        for other, inner in candidates:
            if other == self.veh_id:
                continue
            if here is None:
                here = front_xy if front_xy is not None else vehicle.getPosition(self.veh_id)
            ex, ey = here
            x, y = vehicle.getPosition(other)
            if (x - ex) ** 2 + (y - ey) ** 2 > _NEAR_M * _NEAR_M:
                continue
            if ego is None:
                angle = vehicle.getAngle(self.veh_id) if angle_deg is None else angle_deg
                ego = body_corners(ex, ey, angle, self.length_m, self.width_m)
            body = self._bodies.get(other)
            if body is None:
                body = self._bodies[other] = (vehicle.getLength(other), vehicle.getWidth(other))
            gap = separation_m(ego, body_corners(x, y, vehicle.getAngle(other), *body))
            if gap > 0.0:
                continue
            record = self._touching.get(other)
            if record is None:
                record = {"time": round(t, 3), "foe": other, "lane": lane,
                          "foe_lane": inner if inner is not None else vehicle.getLaneID(other), "depth_m": 0.0}
                self.contacts.append(record)
            record["depth_m"] = round(max(record["depth_m"], -gap), 3)
            touching[other] = record
        self._touching = touching


def heads_into(a: np.ndarray, b: np.ndarray, margin_m: float = 0.3) -> bool:
    """Whether body a (corners, front edge first as body_corners gives them) driving straight on
    would run into body b: some of b lies ahead of a's front, within a's width (+ margin_m
    either side) of a's centre line."""
    front = 0.5 * (a[0] + a[1])
    d = front - 0.5 * (a[2] + a[3])
    d = d / math.hypot(d[0], d[1])
    rel = b - front
    along, lat = rel @ d, rel @ np.array([-d[1], d[0]])
    half = 0.5 * math.hypot(*(a[0] - a[1])) + margin_m
    return bool(along.max() > 0.0 and lat.min() < half and lat.max() > -half)


def place_blocker(sim, ego: np.ndarray, speed_mps: float, decel_mps2: float, min_gap_m: float,
                  near_m: float = 100.0) -> str | None:
    """A vehicle that keeps an ego about to be placed at body `ego` (corners) at `speed_mps` out
    of that place, or None when it is free as SUMO's insertion check would have it: no vehicle
    the ego would run into nearer than its minGap plus its stopping distance (braking at
    `decel_mps2`); none driving into the body nearer than its own minGap plus the secure gap
    SUMO's car-following model gives it to a leader at that speed and deceleration
    (vehicle.getSecureGap); none else within _PLACE_CLEAR_M. For a place SUMO cannot insert at
    itself (an internal lane); vehicles within near_m are looked at."""
    vehicle = sim.vehicle
    centre = ego.mean(axis=0)
    for other in vehicle.getIDList():
        x, y = vehicle.getPosition(other)
        if (x - centre[0]) ** 2 + (y - centre[1]) ** 2 > near_m * near_m:
            continue
        body = body_corners(x, y, vehicle.getAngle(other), vehicle.getLength(other), vehicle.getWidth(other))
        need = _PLACE_CLEAR_M
        if heads_into(ego, body):
            need = max(need, min_gap_m + speed_mps * speed_mps / (2.0 * decel_mps2))
        if heads_into(body, ego):
            v = float(vehicle.getSpeed(other))
            secure = float(vehicle.getSecureGap(other, v, speed_mps, decel_mps2)) if v > 0.0 else 0.0
            need = max(need, float(vehicle.getMinGap(other)) + secure)
        if separation_m(ego, body) < need:  # (the separation is at most their distance)
            return other
    return None


def distance_to_bodies(points: np.ndarray, centres: np.ndarray, headings: np.ndarray, length_m: float,
                       width_m: float) -> np.ndarray:
    """For each of N bodies (rectangles length_m x width_m at `centres` (N x 2), heading
    `headings` [rad]) the distance [m] from its outline to the nearest of `points` (M x 2); 0 for
    a point inside it."""
    d = np.column_stack([np.cos(headings), np.sin(headings)])
    rel = points[None, :, :] - centres[:, None, :]
    along = np.abs(np.einsum("nmk,nk->nm", rel, d)) - 0.5 * length_m
    across = np.abs(rel[..., 1] * d[:, None, 0] - rel[..., 0] * d[:, None, 1]) - 0.5 * width_m
    return np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0)).min(axis=1)

"""The lane plan: the lane driven on each road of a route and the lane changes before each turn.

Right turns from the rightmost lane that has one, left turns from the leftmost, straight on from
the current lane where it continues, else from the nearest lane that does (the paper's Section 2
rule); turnarounds from the rightmost lane onto the rightmost lane (the widest turn), or, across
a median, on SUMO's connection (its internal lane is followed). SUMO lane indices throughout (0 = rightmost).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import PlanningError
from ..network import RoadNetwork, Route
from .corridor import MEDIAN_GAP_M
from .turnaround import median_gap

_RIGHT, _LEFT = ("r", "R"), ("l", "L")


@dataclass(frozen=True)
class JunctionLanes:
    """The connection taken from `from_road` (lane `from_lane`) to `to_road` (lane `to_lane`)."""

    junction: str
    from_road: str
    to_road: str
    from_lane: int
    to_lane: int
    direction: str  # SUMO's s, l, r, L, R, t


@dataclass(frozen=True)
class RoadLanes:
    """On `road`: enter on `entry_lane`, leave on `exit_lane`; `lane_changes` the lanes passed
    through, one change at a time (entry_lane, ..., exit_lane), so len - 1 changes."""

    road: str
    entry_lane: int
    exit_lane: int

    @property
    def lanes(self) -> tuple[int, ...]:
        step = 1 if self.exit_lane >= self.entry_lane else -1
        return tuple(range(self.entry_lane, self.exit_lane + step, step))

    @property
    def num_lane_changes(self) -> int:
        return abs(self.exit_lane - self.entry_lane)


@dataclass(frozen=True)
class LanePlan:
    roads: tuple[RoadLanes, ...]
    junctions: tuple[JunctionLanes, ...]

    @property
    def num_lane_changes(self) -> int:
        return sum(r.num_lane_changes for r in self.roads)


def _drivable(lane, vclass: str) -> bool:
    return lane.allows(vclass)


def drivable_lanes(network: RoadNetwork, road: str, vclass: str = "passenger") -> tuple[int, ...]:
    """SUMO indices of the lanes of `road` that `vclass` may use."""
    edge = network.edge(road)
    return tuple(lane.getIndex() for lane in edge.getLanes() if _drivable(lane, vclass))


def _gap(c) -> float:
    """Squared distance from the end of a connection's from-lane to the start of its to-lane."""
    (ax, ay), (bx, by) = c.getFromLane().getShape()[-1][:2], c.getToLane().getShape()[0][:2]
    return (ax - bx) ** 2 + (ay - by) ** 2


def choose_connection(connections, direction: str, current_lane: int | None):
    """The connection the lane rule takes among `connections` (all of one road pair, drivable)."""
    by_from: dict[int, list] = {}
    for c in connections:
        by_from.setdefault(c.getFromLane().getIndex(), []).append(c)
    if direction in _RIGHT:
        lane = min(by_from)
    elif direction in _LEFT:
        lane = max(by_from)
    elif current_lane is None:
        lane = min(by_from)
    else:
        lane = min(by_from, key=lambda i: (abs(i - current_lane), i))
    # several target lanes from one lane: the one straight ahead of it (nearest start)
    return min(by_from[lane], key=_gap)


def _connections(network: RoadNetwork, a: str, b: str, vclass: str) -> list:
    edge_a = network.edge(a)
    edge_b = network.edge(b)
    conns = edge_a.getOutgoing().get(edge_b, [])
    usable = [c for c in conns if _drivable(c.getFromLane(), vclass) and _drivable(c.getToLane(), vclass)]
    if not usable:
        raise PlanningError(f"no lane of road {a} connects to road {b} for vehicle class {vclass!r}")
    return usable


def _forward(network, route, depart_lane, vclass, conns_per_junction, into=None, wide=frozenset()) -> LanePlan:
    roads, junctions = [], []
    entry = depart_lane
    for k, (a, b) in enumerate(zip(route.roads, route.roads[1:])):
        direction = route.turns[k]
        conns = conns_per_junction[k]
        if into and k in into:
            conns = [c for c in conns if c.getToLane().getIndex() == into[k]]
            if not conns:
                raise PlanningError(f"road {b}: no lane of road {a} continues into its lane {into[k]}")
        c = choose_connection(conns, direction, entry)
        from_lane, to_lane = c.getFromLane().getIndex(), c.getToLane().getIndex()
        if direction == "t" and median_gap(network, a, b) <= MEDIAN_GAP_M:  # from and onto the rightmost lanes: most room
            from_lane, to_lane = min(drivable_lanes(network, a, vclass)), min(drivable_lanes(network, b, vclass))
            if into and k in into:
                to_lane = into[k]
        junction = network.edge(a).getToNode().getID()
        if junction in wide and direction in _RIGHT + _LEFT:
            # from and onto the lanes farthest from the turn's inside that SUMO connects: a turn
            # from a lane without a connection is not allowed there, and SUMO, which maps the ego
            # onto its lanes, holds it at that lane's end (seen on a spider: a minGap collision)
            pick = max if direction in _RIGHT else min
            c = pick(conns, key=lambda c: (c.getFromLane().getIndex(), c.getToLane().getIndex()))
            from_lane, to_lane = c.getFromLane().getIndex(), c.getToLane().getIndex()
        if entry is None:
            entry = from_lane
        roads.append(RoadLanes(a, entry, from_lane))
        junctions.append(JunctionLanes(junction, a, b, from_lane, to_lane, c.getDirection()))
        entry = to_lane
    last = route.roads[-1]
    if entry is None:  # a one-road route: the rightmost drivable lane
        entry = min(drivable_lanes(network, last, vclass))
    roads.append(RoadLanes(last, entry, entry))
    plan = LanePlan(tuple(roads), tuple(junctions))
    _check_drivable(network, plan, vclass)
    return plan


def _check_drivable(network: RoadNetwork, plan: LanePlan, vclass: str) -> None:
    for r in plan.roads:
        allowed = set(drivable_lanes(network, r.road, vclass))
        for lane in r.lanes:
            if lane not in allowed:
                raise PlanningError(
                    f"road {r.road}: lane {lane} (SUMO index) is needed to go from lane {r.entry_lane} to "
                    f"lane {r.exit_lane} but vehicle class {vclass!r} may not use it"
                )


def lane_plan(network: RoadNetwork, route: Route, depart_lane: int | None = None, vclass: str = "passenger",
              into: dict[int, int] | None = None, wide: frozenset = frozenset()) -> LanePlan:
    """The lane plan of `route`. `depart_lane` (SUMO index on the departure road) defaults to the
    lane the first maneuver needs; a straight first junction then takes the lane needing the
    fewest lane changes later. `into` {k: lane}: at junction k enter road k + 1 on that lane
    (so lane changes are made on road k, before). `wide`: junction ids where a right or left turn
    is taken wide, on SUMO's connection farthest from the turn's inside (more room for kappa_max
    than the connection chosen by the lane rule; lane changes before and after).
    Raises PlanningError."""
    first = route.roads[0]
    lanes0 = drivable_lanes(network, first, vclass)
    if not lanes0:
        raise PlanningError(f"road {first} has no lane that vehicle class {vclass!r} may use")
    if depart_lane is not None:
        num = network.road(first).num_lanes
        if not (isinstance(depart_lane, int) and 0 <= depart_lane < num):
            raise PlanningError(f"departure lane {depart_lane!r} does not exist on road {first} (SUMO index 0..{num - 1})")
        if depart_lane not in lanes0:
            raise PlanningError(f"departure lane {depart_lane} of road {first} is closed to vehicle class {vclass!r}")
    conns = [_connections(network, a, b, vclass) for a, b in zip(route.roads, route.roads[1:])]
    if depart_lane is not None or not conns or route.turns[0] in _RIGHT + _LEFT + ("t",):
        return _forward(network, route, depart_lane, vclass, conns, into, wide)
    candidates = sorted({c.getFromLane().getIndex() for c in conns[0]})
    best = None
    for lane in candidates:
        try:
            plan = _forward(network, route, lane, vclass, conns, into, wide)
        except PlanningError:
            continue
        if best is None or plan.num_lane_changes < best.num_lane_changes:
            best = plan
    return best if best is not None else _forward(network, route, candidates[0], vclass, conns, into, wide)

"""plan(): route -> lane plan -> one continuous-curvature Path with its maneuvers."""

from __future__ import annotations

import copy
import math
import weakref
from dataclasses import dataclass

import numpy as np

from ..errors import LaneChangeRoomError, NoRouteError, PlanningAt, PlanningError
from ..geometry import Path
from ..geometry.gears import GearedPath
from ..network import RoadNetwork, Route, shortest_route
from .corridor import CHECK_DS_M, corridor, leaves_message, off_corridor
from .lanes import LanePlan, lane_plan
from .turnaround import near_u_turn
from .via_check import connection_shape, deviation, junctions_off_their_lanes
from .params import PlannerParams
from .legs import Leg, Maneuver, build_legs, fit, fit_turn_to, realize, shrink_turn, split_turn


@dataclass(frozen=True, eq=False)
class Plan:
    """`path` from the departure position to the end of the destination road (a GearedPath when a
    multi-point turn has reverse pieces); `edges` the SUMO edge ids of the route (the ego's SUMO
    route)."""

    route: Route
    path: Path | GearedPath
    maneuvers: tuple[Maneuver, ...]
    params: PlannerParams
    lane_plan: LanePlan
    edges: tuple[str, ...]
    depart_pos: float

    @property
    def lane_changes(self) -> tuple[tuple[float, float, int], ...]:
        """(s_start, s_end, side) of each lane change, side +1 left, -1 right (SUMO lane indices
        grow to the left): what the ego's gap acceptance waits for. A lane change folded into a
        junction's turn (a road too short for it) spans the maneuvers through that junction, its
        side from the lane SUMO's connection enters to the lane the path leaves the junction on."""
        entered = {(j.junction, j.to_road): j.to_lane for j in self.lane_plan.junctions if j.direction != "t"}
        out = []
        for i, m in enumerate(self.maneuvers):
            if m.kind == "lane_change":
                out.append((m.s_start, m.s_end, 1 if m.to_lane > m.from_lane else -1))
                continue
            lane = entered.get((m.junction, m.to_road))
            if m.junction is None or m.road is not None or lane is None or m.to_lane == lane or m.to_road == m.from_road:
                continue
            start = i
            while start > 0 and self.maneuvers[start - 1].junction == m.junction:
                start -= 1
            out.append((self.maneuvers[start].s_start, m.s_end, 1 if m.to_lane > lane else -1))
        return tuple(out)

    def to_json_dict(self, network: RoadNetwork | None = None, ds: float = 0.1) -> dict:
        """route, maneuvers, params and samples every `ds` m ({"s", "x", "y", "theta", "kappa"}, and
        "gear" (+1 forward, -1 reverse) when the path has reverse pieces: s is then the driven arc
        length, theta the vehicle's heading, kappa d(theta)/ds; a cusp is sampled once, with the
        gear of the piece it ends); with `network` the maneuvers also give the paper's lane
        numbers j (lambda_{i-j})."""
        s, x, y, theta, kappa = self.path.sample(ds)

        def lane(road: str, index: int) -> dict:
            d = {"road": road, "lane": index}
            if network is not None:
                r = network.road(road)
                d["j"] = r.paper_j(index)
                d["label"] = r.lane_label(d["j"])
            return d

        maneuvers = []
        for m in self.maneuvers:
            maneuvers.append({
                "kind": m.kind,
                "road": m.road,
                "junction": m.junction,
                "from": lane(m.from_road, m.from_lane),
                "to": lane(m.to_road, m.to_lane),
                "s_start": m.s_start,
                "s_end": m.s_end,
                "peak_kappa": m.peak_kappa,
            })
        samples = {"s": s.tolist(), "x": x.tolist(), "y": y.tolist(), "theta": theta.tolist(), "kappa": kappa.tolist()}
        if isinstance(self.path, GearedPath):
            samples["gear"] = self.path.gear_at(s).tolist()
        return {
            "route": {**self.route.to_json_dict(), "edges": list(self.edges)},
            "lane_plan": [
                {"road": r.road, "entry_lane": r.entry_lane, "exit_lane": r.exit_lane} for r in self.lane_plan.roads
            ],
            "depart_pos": self.depart_pos,
            "length": self.path.length,
            "maneuvers": maneuvers,
            "params": self.params.to_json_dict(),
            "samples": samples,
        }


def _depart(legs: list[Leg], network: RoadNetwork, road: str, lane: int, depart_pos: float) -> list[Leg]:
    """Drop the legs before the departure position (m along the SUMO lane) and start there."""
    sumo_lane = network.edge(road).getLane(lane)
    length = sumo_lane.getLength()
    if not (isinstance(depart_pos, (int, float)) and math.isfinite(depart_pos) and 0.0 <= depart_pos < length):
        raise PlanningError(f"departure position {depart_pos!r} m is not on lane {lane} of road {road} (0 <= pos < {length:.2f})")
    if depart_pos == 0.0:
        return legs
    shape = np.asarray(sumo_lane.getShape(), float)[:, :2]
    seg = np.hypot(*np.diff(shape, axis=0).T)
    cum = np.r_[0.0, np.cumsum(seg)]
    at = depart_pos * cum[-1] / length  # SUMO lane positions may be scaled to the edge length
    k = min(int(np.searchsorted(cum, at, side="right")) - 1, len(seg) - 1)
    point = shape[k] + (at - cum[k]) / seg[k] * (shape[k + 1] - shape[k])
    for i, leg in enumerate(legs):
        if leg.road != road:
            break
        t = leg.along(point)
        if t < leg.t1 or (i + 1 < len(legs) and legs[i + 1].road != road):
            if t >= leg.t1:
                break
            leg.t0 = max(t, leg.t0)
            return legs[i:]
    raise PlanningError(
        f"departure position {depart_pos} m on road {road} leaves no room for the maneuvers before its end"
    )


def plan_route(
    network: RoadNetwork,
    route: Route,
    params: PlannerParams = PlannerParams(),
    depart_pos: float | None = None,
    depart_lane: int | None = None,
    check: bool = True,
    via: frozenset = frozenset(),
) -> Plan:
    """The Plan of a given route (see `plan`); `check=False` skips the corridor check. Where a
    junction's turn does not fit (too short, or leaving the corridor), or a road is too short
    for the turns at its ends, the legs there follow the junctions' internal lanes instead (up
    to _VIA_ROUNDS times); where a turn leaves its lanes that way too it is taken wide, on SUMO's
    connection farthest from its inside (lanes.lane_plan's `wide`, at up to _WIDE_ROUNDS
    junctions); the first failure is reported when that does not help either. `via`:
    junction ids where the legs follow the internal lanes from the start."""
    if not isinstance(params, PlannerParams):
        raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
    via, wide, around, shift, unshifted = frozenset(via), frozenset(), frozenset(), {}, set()
    first = None
    for _ in range(_VIA_ROUNDS + _WIDE_ROUNDS + _AROUND_ROUNDS + _SHIFT_ROUNDS * len(_SHIFTS_M) + 1):
        try:
            p = _plan_route(network, route, params, depart_pos, depart_lane, check, via, wide, around, shift)
        except PlanningAt as exc:
            first = first or exc
            more = _via_junctions(network, route, exc) - via
            if more:
                via |= more
                continue
            # a near-U-turn that fits neither as a corner nor along the internal lane: turned around
            u = frozenset(j.junction for j in _route_junctions(network, route, params, depart_lane, wide)
                          if j.junction in _via_junctions(network, route, exc) and near_u_turn(network, j)) - around
            if u and len(around) < _AROUND_ROUNDS:
                around |= u
                continue
            # a turn that leaves its lanes: taken farther to the outside within its lanes
            o = shift.get(exc.junction, 0.0)
            if exc.junction is not None and exc.junction not in unshifted and (o or len(shift) < _SHIFT_ROUNDS) and any(
                    j.junction == exc.junction and j.direction in "rRlL"
                    for j in _route_junctions(network, route, params, depart_lane, wide)):
                if o < _SHIFTS_M[-1]:  # the corner turn, shifted (not along the internal lane)
                    shift = {**shift, exc.junction: next(x for x in _SHIFTS_M if x > o)}
                    via -= {exc.junction}
                    continue
                # no shift helped: the lanes' centre lines again, then wide
                shift = {k: v for k, v in shift.items() if k != exc.junction}
                unshifted.add(exc.junction)
            # a turn that leaves its lanes along the internal lane too: taken wide, lane to lane
            if exc.junction is None or exc.junction in wide or len(wide) == _WIDE_ROUNDS:
                break
            wide |= {exc.junction}
            via -= {exc.junction}
        else:
            return _along_internal_lanes(p, network, route, params, depart_pos, depart_lane, check, via, wide, around,
                                         shift)
    raise first


def _route_junctions(network, route, params, depart_lane, wide) -> tuple:
    """The JunctionLanes of the route's lane plan (none when it has no lane plan)."""
    try:
        return lane_plan(network, route, depart_lane, params.vclass, None, wide).junctions
    except PlanningError:
        return ()


def _along_internal_lanes(p: Plan, network, route, params, depart_pos, depart_lane, check, via, wide,
                          around=frozenset(), shift=None) -> Plan:
    """`p`, or where its path crosses a junction more than params.max_via_deviation_m from the
    connection's internal lane (a wide left turn, a skewed junction), the plan whose corner turn
    there is sized to the connection's lanes (`_fit_to_lanes`), and where that is still too far,
    the plan that follows the internal lanes there, when that can be planned: a junction where
    following them fails keeps its corner turn and the others are tried again without it (one such
    junction had left the other four of a route at 2.8 m from their lanes, where SUMO loses the
    ego's position and its follower drove into it)."""
    # (a shifted junction is checked too: shifts are keyed by junction, so where a route crosses
    # one twice the other crossing's turn is shifted as well, and had run 6 m from its lane)
    skip = via | wide | around

    def off(q: Plan) -> frozenset:
        return junctions_off_their_lanes(network, q.path, q.maneuvers, params.max_via_deviation_m,
                                         params.near_lane_clearance_m) - skip

    far = off(p)
    if not far:
        return p
    fitted = frozenset()
    try:
        q = _plan_route(network, route, params, depart_pos, depart_lane, check, via, wide, around, shift, far)
        still = off(q)
        if still <= far:  # (sizing a turn moved no other junction off its lanes)
            p, fitted, far = q, far, still
    except PlanningError:
        pass
    while far:
        try:
            return _plan_route(network, route, params, depart_pos, depart_lane, check, via | far, wide, around, shift,
                               fitted - far)
        except PlanningAt as exc:  # the internal lane cannot be followed there: the corner turn stays
            failed = _via_junctions(network, route, exc) & far
            if not failed:
                return p
            far -= failed
        except PlanningError:
            return p
    return p


def _fit_to_lanes(network, lanes: LanePlan, legs: list, joints: list, params: PlannerParams, fitted) -> None:
    """Size the corner turn at each junction of `fitted` to the connection's lanes it takes
    (legs.fit_turn_to), within the room its legs leave it."""
    for i, joint in enumerate(joints):
        if joint.kind != "turn" or joint.turnaround is not None or joint.junction not in fitted or joint.T == 0.0:
            continue
        a, b = legs[i], legs[i + 1]
        jl = next((j for j in lanes.junctions if j.junction == joint.junction and j.from_road == a.road
                   and j.to_road == b.road), None)
        shape = None if jl is None else connection_shape(network, jl)
        if shape is not None:
            fit_turn_to(legs, joints, i, params,
                        lambda path, shape=shape: deviation(path, shape, 0.0, path.length, _FIT_DS_M))


_VIA_ROUNDS = 2
_FIT_DS_M = 0.5  # the sampling of a turn being sized to its lanes (the check after it samples finer)
_WIDE_ROUNDS = 2  # junctions where a turn may be taken wide (lanes farthest from its inside)
_AROUND_ROUNDS = 2  # near-U-turns that may be turned around (a U-turn or three-point turn)
_SHIFT_ROUNDS = 2  # junctions where a turn may be taken to the outside within its lanes
_SHIFTS_M = (0.5, 1.0)  # how far, tried in turn


def _via_junctions(network: RoadNetwork, route: Route, exc: PlanningAt) -> frozenset:
    """The route's junctions where `exc` is located: its junction, or those at both ends of its road."""
    out = set()
    if exc.junction is not None:
        out.add(exc.junction)
    if exc.road is not None and exc.road in route.roads:
        k = route.roads.index(exc.road)
        edge = network.edge(exc.road)
        if k > 0:
            out.add(edge.getFromNode().getID())
        if k < len(route.roads) - 1:
            out.add(edge.getToNode().getID())
    return frozenset(out)


def _plan_route(network, route, params, depart_pos, depart_lane, check, via, wide=frozenset(),
                around=frozenset(), shift=None, fitted=frozenset()) -> Plan:
    pos = 0.0 if depart_pos is None else depart_pos
    into: dict[int, int] = {}  # junction k -> lane entered on road k + 1 (lane changes moved to road k)
    merged: set = set()  # roads k whose lane changes are folded into junction k - 1's turn
    first = None
    while True:
        lanes = lane_plan(network, route, depart_lane, params.vclass, into, wide)
        try:
            legs, joints = build_legs(network, lanes, params, via, frozenset(merged), around, shift)
            kept = _depart(legs, network, route.roads[0], lanes.roads[0].entry_lane, pos)
            joints = joints[len(legs) - len(kept):]
            fit(kept, joints, params)
            if fitted:
                _fit_to_lanes(network, lanes, kept, joints, params, fitted)
            spans: list = []
            path, maneuvers = realize(kept, joints, params, lanes, spans)
            break
        except LaneChangeRoomError as exc:
            first = first or exc
            if not _earlier_lane_changes(network, route, lanes, route.roads.index(exc.road), into, merged,
                                         lambda: lane_plan(network, route, depart_lane, params.vclass, into, wide)):
                raise PlanningAt(str(first), first.road) from None
    edges = tuple(network.road(r).edge_id for r in route.roads)
    if not check:
        return Plan(route, path, tuple(maneuvers), params, lanes, edges, float(pos))
    corr = corridor(network, route.roads, lanes.junctions)
    attempt = _Attempt(kept, joints, path, maneuvers, spans, off_corridor(corr, path, CHECK_DS_M))
    for repair in (_shrunk, _split):  # each returns a new attempt or None
        if not len(attempt.bad):
            break
        better = repair(attempt, corr, params, lanes)
        if better is not None and len(better.bad) <= len(attempt.bad):
            attempt = better
    result = Plan(route, attempt.path, tuple(attempt.maneuvers), params, lanes, edges, float(pos))
    if len(attempt.bad):
        near = next((m for m in result.maneuvers if m.s_start <= attempt.bad[0] <= m.s_end), None)
        raise PlanningAt(leaves_message(result, attempt.bad), near and near.road, near and near.junction)
    return result


def _earlier_lane_changes(network, route, lanes: LanePlan, k: int, into: dict, merged: set, replan) -> bool:
    """Move the lane changes that do not fit on road k earlier (editing `into` and `merged`):
    onto road k - 1 (entering road k on its exit lane) where SUMO connects road k - 1 to that
    lane; else into the junction before road k (road k - 1's lane joins road k's exit lane in
    that junction's turn); else, when road k holds lane changes moved there from road k + 1,
    those into the junction before road k + 1 instead. False when none is left to try."""
    def straight_in(j: int) -> bool:  # junction j (before road j + 1) is no turnaround
        return route.turns[j] != "t"

    if k > 0 and (k - 1) not in into and k not in merged:
        into[k - 1] = lanes.roads[k].exit_lane
        try:
            replan()
            return True
        except PlanningError:  # the lane needed does not continue from the road before
            del into[k - 1]
    if k > 0 and k not in merged and straight_in(k - 1):
        merged.add(k)
        return True
    if k in into and (k + 1) not in merged and straight_in(k):
        del into[k]
        merged.add(k + 1)
        return True
    return False


@dataclass
class _Attempt:
    """A realized geometry and where it leaves the corridor (`bad`: arc lengths)."""

    legs: list
    joints: list
    path: object
    maneuvers: list
    spans: list
    bad: np.ndarray


def _realized(corr, legs, joints, params, lanes) -> _Attempt:
    spans: list = []
    path, maneuvers = realize(legs, joints, params, lanes, spans)
    return _Attempt(legs, joints, path, maneuvers, spans, off_corridor(corr, path, CHECK_DS_M))


def _shrunk(attempt: _Attempt, corr, params, lanes) -> _Attempt | None:
    """The attempt with each turn that leaves the corridor shrunk (in place), or None if none was."""
    if not _shrink_leaving_turns(corr, attempt.legs, attempt.joints, params, attempt.spans, attempt.bad):
        return None
    return _realized(corr, attempt.legs, attempt.joints, params, lanes)


def _split(attempt: _Attempt, corr, params, lanes) -> _Attempt | None:
    """A copy of the attempt with each junction turn that leaves the corridor split at the lanes'
    ends, fitted and shrunk where it still leaves; None if there is none or it does not fit."""
    legs, joints = _split_leaving_turns(attempt.legs, attempt.joints, attempt.spans, attempt.bad)
    if legs is None:
        return None
    try:
        fit(legs, joints, params)
        split = _realized(corr, legs, joints, params, lanes)
        return (_shrunk(split, corr, params, lanes) or split) if len(split.bad) else split
    except PlanningError:
        return None


_TURN_DS_M = 0.05  # corridor check spacing along one turn being shrunk, m


def _shrink_leaving_turns(corr, legs, joints, params, spans, bad) -> bool:
    """Shrink the xc of each turn (junction, smoothing or S curve) that leaves the corridor until it
    stays in (see legs.shrink_turn); True if any was shrunk."""
    leaves = lambda p: len(off_corridor(corr, p, _TURN_DS_M)) > 0  # noqa: E731
    shrunk = False
    for s0, s1, i in spans:
        if np.any((bad >= s0 - CHECK_DS_M) & (bad <= s1 + CHECK_DS_M)):
            shrunk |= shrink_turn(legs, joints, i, params.kappa_max, leaves)
    return shrunk


def _split_leaving_turns(legs, joints, spans, bad):
    """Copies of legs and joints with each junction turn that leaves the corridor split at the
    lanes' ends (see legs.split_turn), or (None, None) if there is none."""
    hit = sorted({i for s0, s1, i in spans if np.any((bad >= s0 - CHECK_DS_M) & (bad <= s1 + CHECK_DS_M))}, reverse=True)
    legs2, joints2 = [copy.copy(leg) for leg in legs], [copy.copy(j) for j in joints]
    if not any([split_turn(legs2, joints2, i) for i in hit]):
        return None, None
    return legs2, joints2


def plan(
    network: RoadNetwork,
    origin: str,
    destination: str,
    params: PlannerParams = PlannerParams(),
    depart_pos: float | None = None,
    depart_lane: int | None = None,
    check: bool = True,
) -> Plan:
    """Shortest route from road `origin` to road `destination`, its lane plan and one G2 path from
    `depart_pos` m along the departure lane (default 0: the road's start) to the end of the
    destination road. `depart_lane` (SUMO index) defaults to the lane the first maneuver needs.
    The path is checked to stay on its roads' lanes and in its junctions (skip with `check=False`).
    Where the shortest route turns around or uses lanes closed to `params.vclass`, the shortest
    one that does neither is taken (one that turns around only where there is no other); where its path cannot be planned at a junction or on a road
    (a turn or lane change that does not fit within kappa_max on the lanes), the shortest route
    avoiding that junction's turn or that road's turns is tried, up to `params.reroutes` times
    (not for a failure on the departure road when `depart_pos` or `depart_lane` is given).
    Raises UnknownRoadError, NoRouteError (also when no route is drivable by `params.vclass`) or
    PlanningError (the first route's reason)."""
    route = shortest_route(network, origin, destination)
    allowed = _drivable_arcs(network, params.vclass)
    if any((a, b) not in allowed for a, b in zip(route.roads, route.roads[1:])):
        route = _preferred_route(network, origin, destination, params.vclass)
    avoid: set = set()
    first, tried = None, 0
    while True:
        try:
            return plan_route(network, route, params, depart_pos, depart_lane, check)
        except PlanningAt as exc:
            first = first or exc
            if tried == params.reroutes:
                break
            if exc.road == origin and (depart_pos is not None or depart_lane is not None):
                break  # the departure asked for leaves no room: not a matter of the route
            arcs = _arcs_at(network, route, exc) - avoid
            if not arcs:
                break
            avoid |= arcs
            try:
                route = _preferred_route(network, origin, destination, params.vclass, avoid)
            except NoRouteError:
                break
            tried += 1
    raise PlanningError(f"{first} (and {tried} other route(s) avoiding it failed too)" if tried else str(first)) from None


def _arcs_at(network: RoadNetwork, route: Route, exc: PlanningAt) -> set:
    """The arcs (road, next road) of `route` at the junction or road where `exc` is located."""
    arcs = set()
    for k, (a, b) in enumerate(zip(route.roads, route.roads[1:])):
        if exc.road is not None and exc.road in (a, b):
            arcs.add((a, b))
        if exc.junction is not None and exc.junction == network.edge(a).getToNode().getID():
            arcs.add((a, b))
    return arcs


_ARCS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _preferred_route(network: RoadNetwork, origin: str, destination: str, vclass: str, avoid=frozenset()) -> Route:
    """The shortest drivable route without a turnaround, else the shortest one with turnarounds."""
    try:
        return _drivable_route(network, origin, destination, vclass, avoid)
    except NoRouteError:
        return _drivable_route(network, origin, destination, vclass, avoid, turnarounds=True)


def _drivable_arcs(network: RoadNetwork, vclass: str, turnarounds: bool = False) -> frozenset:
    """Arcs (a, b) of the road digraph with a lane connection that `vclass` may drive (turnarounds,
    SUMO's direction 't', only if `turnarounds`)."""
    per_net = _ARCS.setdefault(network, {})
    if (vclass, turnarounds) not in per_net:
        arcs = set()
        for a, b, data in network.graph.edges(data=True):
            if data["direction"] == "t" and not turnarounds:
                continue
            edge_a = network.edge(a)
            edge_b = network.edge(b)
            if any(c.getFromLane().allows(vclass) and c.getToLane().allows(vclass)
                   for c in edge_a.getOutgoing().get(edge_b, [])):
                arcs.add((a, b))
        per_net[vclass, turnarounds] = frozenset(arcs)
    return per_net[vclass, turnarounds]


def _drivable_route(network: RoadNetwork, origin: str, destination: str, vclass: str, avoid=frozenset(),
                    turnarounds: bool = False) -> Route:
    """The shortest route over connections `vclass` may drive that takes no arc of `avoid` and
    turns around only if `turnarounds`."""
    import networkx as nx

    graph, arcs = network.graph, _drivable_arcs(network, vclass, turnarounds)
    view = nx.subgraph_view(graph, filter_edge=lambda a, b: (a, b) in arcs and (a, b) not in avoid)
    try:
        cost, roads = nx.bidirectional_dijkstra(view, origin, destination, weight="weight")
    except nx.NetworkXNoPath:
        raise NoRouteError(
            f"no route from {origin} to {destination} for vehicle class {vclass!r}"
            + ("" if turnarounds else " without turning around")
        ) from None
    turns = tuple(graph[a][b]["direction"] for a, b in zip(roads, roads[1:]))
    return Route(roads=tuple(roads), turns=turns, cost=float(cost))

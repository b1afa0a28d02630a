"""plan(): route -> lane plan -> one continuous-curvature Path with its maneuvers."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError
from ..geometry import Path
from ..network import RoadNetwork, Route, shortest_route
from .corridor import check_corridor
from .lanes import LanePlan, lane_plan
from .params import PlannerParams
from .reference import Leg, Maneuver, build_legs, fit, realize


@dataclass(frozen=True, eq=False)
class Plan:
    """`path` from the departure position to the end of the destination road; `edges` the SUMO
    edge ids of the route (the ego's SUMO route)."""

    route: Route
    path: Path
    maneuvers: tuple[Maneuver, ...]
    params: PlannerParams
    lane_plan: LanePlan
    edges: tuple[str, ...]
    depart_pos: float

    def to_json_dict(self, network: RoadNetwork | None = None, ds: float = 0.1) -> dict:
        """route, maneuvers, params and samples every `ds` m ({"s", "x", "y", "theta", "kappa"});
        with `network` the maneuvers also give the paper's lane numbers j (lambda_{i-j})."""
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
        return {
            "route": {**self.route.to_json_dict(), "edges": list(self.edges)},
            "lane_plan": [
                {"road": r.road, "entry_lane": r.entry_lane, "exit_lane": r.exit_lane} for r in self.lane_plan.roads
            ],
            "depart_pos": self.depart_pos,
            "length": self.path.length,
            "maneuvers": maneuvers,
            "params": self.params.to_json_dict(),
            "samples": {"s": s.tolist(), "x": x.tolist(), "y": y.tolist(), "theta": theta.tolist(), "kappa": kappa.tolist()},
        }


def _depart(legs: list[Leg], network: RoadNetwork, road: str, lane: int, depart_pos: float) -> list[Leg]:
    """Drop the legs before the departure position (m along the SUMO lane) and start there."""
    sumo_lane = network.net.getEdge(network.road(road).edge_id).getLane(lane)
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
) -> Plan:
    """The Plan of a given route (see `plan`); `check=False` skips the corridor check."""
    if not isinstance(params, PlannerParams):
        raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
    lanes = lane_plan(network, route, depart_lane, params.vclass)
    legs, joints = build_legs(network, lanes, params)
    pos = 0.0 if depart_pos is None else depart_pos
    kept = _depart(legs, network, route.roads[0], lanes.roads[0].entry_lane, pos)
    joints = joints[len(legs) - len(kept):]
    fit(kept, joints, params)
    path, maneuvers = realize(kept, joints, params, lanes)
    edges = tuple(network.road(r).edge_id for r in route.roads)
    result = Plan(route, path, tuple(maneuvers), params, lanes, edges, float(pos))
    if check:
        check_corridor(network, result)
    return result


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
    one that does neither is taken.
    Raises UnknownRoadError, NoRouteError or PlanningError."""
    route = shortest_route(network, origin, destination)
    allowed = _drivable_arcs(network, params.vclass)
    if any((a, b) not in allowed for a, b in zip(route.roads, route.roads[1:])):
        route = _drivable_route(network, origin, destination, params.vclass)
    return plan_route(network, route, params, depart_pos, depart_lane, check)


_ARCS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _drivable_arcs(network: RoadNetwork, vclass: str) -> frozenset:
    """Arcs (a, b) of the road digraph with a lane connection that `vclass` may drive, no turnarounds."""
    per_net = _ARCS.setdefault(network, {})
    if vclass not in per_net:
        arcs = set()
        for a, b, data in network.graph.edges(data=True):
            if data["direction"] == "t":
                continue
            edge_a = network.net.getEdge(network.roads[a].edge_id)
            edge_b = network.net.getEdge(network.roads[b].edge_id)
            if any(c.getFromLane().allows(vclass) and c.getToLane().allows(vclass)
                   for c in edge_a.getOutgoing().get(edge_b, [])):
                arcs.add((a, b))
        per_net[vclass] = frozenset(arcs)
    return per_net[vclass]


def _drivable_route(network: RoadNetwork, origin: str, destination: str, vclass: str) -> Route:
    """The shortest route over connections `vclass` may drive that never turns around."""
    import networkx as nx

    graph, arcs = network.graph, _drivable_arcs(network, vclass)
    view = nx.subgraph_view(graph, filter_edge=lambda a, b: (a, b) in arcs)
    try:
        cost, roads = nx.bidirectional_dijkstra(view, origin, destination, weight="weight")
    except nx.NetworkXNoPath:
        raise PlanningError(
            f"no route from {origin} to {destination} for vehicle class {vclass!r} without turning around"
        ) from None
    turns = tuple(graph[a][b]["direction"] for a, b in zip(roads, roads[1:]))
    return Route(roads=tuple(roads), turns=turns, cost=float(cost))

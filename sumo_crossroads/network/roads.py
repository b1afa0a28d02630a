"""Roads and lanes of any SUMO network, with the paper's naming, and the road digraph (Fig. 2).

A road r_i is a non-internal edge (all lanes with the same traffic direction); its name is the
edge id (`r11` in the Fig. 1 map, any id in a user's network). Lane lambda_{i-j}: j = 1 is the
leftmost lane, increasing to the right; a single-lane road has j = 0. SUMO numbers lanes from
the right (index 0 = rightmost), so on a road with n lanes lambda_{i-j} is SUMO index n - j.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx

from ..errors import NetworkError, UnknownRoadError


@dataclass(frozen=True)
class Road:
    name: str
    edge_id: str
    num_lanes: int
    length: float  # m, from the start junction's centre to the end junction's centre (Fig. 2 cost)
    lane_length: float  # m, SUMO's lane length (cut at the junctions)
    direction: float  # rad, heading from start to end, counter-clockwise from +x

    @property
    def number(self) -> int | None:
        """i of r_i when the road is named `r<i>`, else None."""
        m = re.fullmatch(r"r(\d+)", self.name)
        return int(m.group(1)) if m else None

    def paper_lanes(self) -> tuple[int, ...]:
        """The valid j, leftmost first: (0,) for a single lane, else 1..n."""
        return (0,) if self.num_lanes == 1 else tuple(range(1, self.num_lanes + 1))

    def sumo_index(self, j: int) -> int:
        """SUMO lane index of lambda_{i-j}."""
        if j not in self.paper_lanes():
            raise ValueError(f"road {self.name} has no lane j={j} (valid: {list(self.paper_lanes())})")
        return 0 if self.num_lanes == 1 else self.num_lanes - j

    def paper_j(self, sumo_index: int) -> int:
        """j of the lane with this SUMO index."""
        if not 0 <= sumo_index < self.num_lanes:
            raise ValueError(f"road {self.name} has no SUMO lane index {sumo_index} (0..{self.num_lanes - 1})")
        return 0 if self.num_lanes == 1 else self.num_lanes - sumo_index

    def lane_id(self, j: int) -> str:
        """SUMO lane id of lambda_{i-j}."""
        return f"{self.edge_id}_{self.sumo_index(j)}"

    def lane_label(self, j: int) -> str:
        """The paper's name, e.g. 'lambda_1-2' (the edge id stands for i when not r_i)."""
        self.sumo_index(j)
        return f"lambda_{self.number if self.number is not None else self.name}-{j}"


@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """A loaded network: `.net` the sumolib Net, `.roads` {name: Road}, `.graph` the road digraph.

    Arc a -> b of `.graph` exists iff a lane of a connects to a lane of b; its attributes are
    `direction` (SUMO's s, l, r, t, L, R), `lanes` ((from SUMO index, to SUMO index), ...),
    `weight` (length of the departure road a, Fig. 2) and `lane_length` (a's SUMO lane length).
    Treat `.graph` as read-only: routing caches a sparse copy of it.
    """

    path: Path
    net: object
    roads: dict[str, Road]
    graph: nx.DiGraph
    _routing_cache: dict = field(default_factory=dict, init=False, repr=False)

    def road(self, name: str) -> Road:
        """The road called `name`; UnknownRoadError (with close names) if there is none."""
        try:
            return self.roads[name]
        except (KeyError, TypeError):
            raise UnknownRoadError(_unknown_road_message(name, self.roads, self.path)) from None

    def edge(self, name: str):
        """The sumolib Edge of road `name` (its lanes: `.getLanes()`, `.getLane(index)`);
        UnknownRoadError if there is none."""
        return self.net.getEdge(self.road(name).edge_id)


def _unknown_road_message(name: str, roads: dict[str, Road], path: Path) -> str:
    close = difflib.get_close_matches(str(name), list(roads), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown road {name!r} in {path.name}{hint}"


def _polyline_length(points) -> float:
    return float(sum(math.dist(a[:2], b[:2]) for a, b in zip(points, points[1:])))


def road_from_edge(edge) -> Road:
    raw = edge.getRawShape()
    (x0, y0), (x1, y1) = raw[0][:2], raw[-1][:2]
    return Road(
        name=edge.getID(),
        edge_id=edge.getID(),
        num_lanes=len(edge.getLanes()),
        length=_polyline_length(raw),
        lane_length=float(edge.getLength()),
        direction=math.atan2(y1 - y0, x1 - x0),
    )


def road_graph(net, roads: dict[str, Road]) -> nx.DiGraph:
    """The road digraph of Fig. 2 from the network's lane connections."""
    graph = nx.DiGraph()
    graph.add_nodes_from(roads)
    for name, road in roads.items():
        for to_edge, conns in net.getEdge(road.edge_id).getOutgoing().items():
            if to_edge.getID() not in roads or not conns:
                continue
            graph.add_edge(
                name,
                to_edge.getID(),
                direction=conns[0].getDirection(),
                lanes=tuple((c.getFromLane().getIndex(), c.getToLane().getIndex()) for c in conns),
                weight=road.length,
                lane_length=road.lane_length,
            )
    return graph


def load_network(path: str | os.PathLike | None = None) -> RoadNetwork:
    """Read a SUMO `.net.xml` (default: the bundled Fig. 1 map) into roads and the road digraph.

    Raises NetworkError if the file is missing, malformed or has no roads. Internal (junction)
    lanes are loaded too (`net.getLane(':...')`), for the planner and the SUMO bridge.
    """
    if path is None:
        from .fig1 import fig1_net_path

        path = fig1_net_path()
    path = Path(path)
    if not path.is_file():
        raise NetworkError(f"network file not found: {path}")
    import sumolib

    try:
        net = sumolib.net.readNet(str(path), withInternal=True)
    except Exception as exc:  # sumolib raises whatever its SAX handler hits on a broken file
        raise NetworkError(f"malformed network file {path}: {type(exc).__name__}: {exc}") from exc
    roads = {e.getID(): road_from_edge(e) for e in net.getEdges(withInternal=False)}
    if not roads:
        raise NetworkError(f"network file {path} has no roads (is it a SUMO .net.xml?)")
    return RoadNetwork(path=path, net=net, roads=roads, graph=road_graph(net, roads))

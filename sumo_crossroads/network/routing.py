"""Dijkstra over the road digraph: the road sequence from the departure road to the destination."""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

from ..errors import NoRouteError
from .roads import RoadNetwork

WEIGHTS = ("weight", "lane_length")


@dataclass(frozen=True)
class Route:
    """`roads[0]` the departure road, `roads[-1]` the destination; `turns[k]` is SUMO's direction
    letter (s, l, r, t, L, R) from `roads[k]` to `roads[k+1]`; `cost` the sum of the departure
    roads' lengths (every road but the last), m."""

    roads: tuple[str, ...]
    turns: tuple[str, ...]
    cost: float

    def to_json_dict(self) -> dict:
        return {"route": list(self.roads), "turns": list(self.turns), "cost": self.cost}


def shortest_route(network: RoadNetwork, origin: str, destination: str, weight: str = "weight") -> Route:
    """The shortest route from road `origin` to road `destination` (Dijkstra).

    `weight="weight"` costs each arc the departure road's length centre to centre (the paper's
    Fig. 2); `weight="lane_length"` uses SUMO's lane lengths instead (what sumolib's
    `getShortestPath` minimises). Raises UnknownRoadError or NoRouteError.
    """
    if weight not in WEIGHTS:
        raise ValueError(f"weight {weight!r}: one of {', '.join(WEIGHTS)}")
    network.road(origin)
    network.road(destination)
    graph = network.graph
    try:
        cost, roads = nx.bidirectional_dijkstra(graph, origin, destination, weight=weight)
    except nx.NetworkXNoPath:
        raise NoRouteError(f"no route from {origin} to {destination} in {network.path.name}") from None
    turns = tuple(graph[a][b]["direction"] for a, b in zip(roads, roads[1:]))
    return Route(roads=tuple(roads), turns=turns, cost=float(cost))

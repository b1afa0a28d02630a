"""Dijkstra over the road digraph: the road sequence from the departure road to the destination."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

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

    def __str__(self) -> str:
        """e.g. "r11 -r-> r32 -r-> r5 -s-> r10 -l-> r15"."""
        return " ".join(f"{a} -{t}->" for a, t in zip(self.roads, self.turns)) + f" {self.roads[-1]}"


def _sparse_graph(network: RoadNetwork, weight: str) -> tuple[list[str], dict[str, int], csr_matrix]:
    """The road digraph as a CSR matrix of arc costs (built once per network and weight)."""
    graph = network.graph
    key = (weight, graph.number_of_nodes())  # O(1); number_of_edges() walks the whole graph
    cached = network._routing_cache.get(weight)
    if cached is not None and cached[0] == key:
        return cached[1]
    names = list(graph)
    index = {name: i for i, name in enumerate(names)}
    arcs = [(index[a], index[b], max(w, 1e-12)) for a, b, w in graph.edges(data=weight)]  # 0 = no arc in csgraph
    rows, cols, costs = (np.array(v) for v in zip(*arcs)) if arcs else (np.array([], int),) * 2 + (np.array([]),)
    matrix = csr_matrix((costs, (rows, cols)), shape=(len(names), len(names)))
    network._routing_cache[weight] = (key, (names, index, matrix))
    return names, index, matrix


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
    names, index, matrix = _sparse_graph(network, weight)
    source, target = index[origin], index[destination]
    dist, predecessors = dijkstra(matrix, directed=True, indices=source, return_predecessors=True)
    if not np.isfinite(dist[target]):
        raise NoRouteError(f"no route from {origin} to {destination} in {network.path.name}")
    sequence = [target]
    while sequence[-1] != source:
        sequence.append(int(predecessors[sequence[-1]]))
    roads = tuple(names[i] for i in reversed(sequence))
    arcs = [graph[a][b] for a, b in zip(roads, roads[1:])]
    return Route(
        roads=roads,
        turns=tuple(arc["direction"] for arc in arcs),
        cost=float(sum(arc[weight] for arc in arcs)),  # sum of departure-road lengths (Fig. 2)
    )

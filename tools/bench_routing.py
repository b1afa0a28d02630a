"""Routing benchmark: Dijkstra (`shortest_route`) on a one-way grid, after the network is loaded.

    /work/venv/bin/python tools/bench_routing.py           # 60 x 60 grid, 1000 random queries
    /work/venv/bin/python tools/bench_routing.py --quick   # 20 x 20 grid, 200 queries
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import tempfile
import time

import networkx as nx

from sumo_crossroads.network import build_grid, load_network, shortest_route


def run(quick: bool, network=None, size: int | None = None) -> dict:
    """`network`: an already loaded grid of `size` x `size` (tools/bench.py passes a cached 60 x 60
    one); without it one is built and loaded here."""
    queries = 200 if quick else 1000
    t0 = t1 = t2 = None
    if network is None:
        size = 20 if quick else 60
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            path = build_grid(tmp, size, size)
            t1 = time.perf_counter()
            network = load_network(path)
            t2 = time.perf_counter()
    rng = random.Random(1)
    roads = sorted(max(nx.strongly_connected_components(network.graph), key=len))  # all pairs routable
    pairs = [tuple(rng.sample(roads, 2)) for _ in range(queries)]
    per_query = []
    for origin, destination in pairs:
        t = time.perf_counter()
        shortest_route(network, origin, destination)
        per_query.append(time.perf_counter() - t)
    return {
        "grid": f"{size}x{size}",
        "roads": len(network.roads),
        "arcs": network.graph.number_of_edges(),
        "build_s": None if t0 is None else round(t1 - t0, 3),
        "load_s": None if t0 is None else round(t2 - t1, 3),
        "queries": queries,
        "median_query_ms": round(1e3 * statistics.median(per_query), 3),
        "p95_query_ms": round(1e3 * sorted(per_query)[int(0.95 * queries) - 1], 3),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 x 20 grid and 200 queries")
    print(json.dumps(run(parser.parse_args().quick), indent=2))

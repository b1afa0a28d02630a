"""Planning benchmark: plan() (route + lane plan + path + corridor check) after the network is loaded,
for r11 -> r15 on the Fig. 1 map (target <= 5 ms), random routes on a 60 x 60 grid (<= 50 ms) and
turnaround plans on dead-end streets: a three-point turn (1 lane each way) and a U-turn (3 lanes)
(<= 20 ms).

    /work/venv/bin/python tools/bench_planning.py           # 60 x 60 grid, 200 random routes
    /work/venv/bin/python tools/bench_planning.py --quick   # 20 x 20 grid, 50 routes
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import tempfile
import time

import networkx as nx

from sumo_crossroads.network import build_dead_end, build_grid, load_network
from sumo_crossroads.planning import plan


def _times(network, pairs, repeat: int = 1, **kwargs) -> list[float]:
    out = []
    for origin, destination in pairs:
        for _ in range(repeat):
            t = time.perf_counter()
            plan(network, origin, destination, **kwargs)
            out.append(time.perf_counter() - t)
    return out


def _ms(values: list[float], q: float | None = None) -> float:
    v = statistics.median(values) if q is None else sorted(values)[max(int(q * len(values)) - 1, 0)]
    return round(1e3 * v, 3)


def run(quick: bool, network=None, size: int | None = None) -> dict:
    """`network`: an already loaded grid of `size` x `size` (tools/bench.py passes a cached 60 x 60
    one); without it one is built and loaded here."""
    fig1 = load_network()
    plan(fig1, "r11", "r15")  # warm the per-network caches
    r11 = _times(fig1, [("r11", "r15")], repeat=50 if quick else 200)
    r11_nocheck = _times(fig1, [("r11", "r15")], repeat=50 if quick else 200, check=False)
    routes = 50 if quick else 200
    if network is None:
        size = 20 if quick else 60
        with tempfile.TemporaryDirectory() as tmp:
            network = load_network(build_grid(tmp, size, size))
    rng = random.Random(1)
    roads = sorted(max(nx.strongly_connected_components(network.graph), key=len))
    pairs = [tuple(rng.sample(roads, 2)) for _ in range(routes)]
    plan(network, *pairs[0])
    grid = _times(network, pairs)
    grid_nocheck = _times(network, pairs, check=False)
    lengths = [plan(network, a, b, check=False).path.length for a, b in pairs[:20]]
    turnaround = {}
    with tempfile.TemporaryDirectory() as tmp:
        for lanes, kind in ((1, "multi_point_turn"), (3, "u_turn")):
            dead_end = load_network(build_dead_end(tmp, lanes=lanes))
            assert any(m.kind == kind for m in plan(dead_end, "in", "out").maneuvers)
            turnaround[f"turnaround_{kind}_median_ms"] = _ms(_times(dead_end, [("in", "out")], repeat=20 if quick else 100))
    return {
        **turnaround,
        "fig1_r11_r15_median_ms": _ms(r11),
        "fig1_r11_r15_no_check_median_ms": _ms(r11_nocheck),
        "grid": f"{size}x{size}",
        "grid_routes": routes,
        "grid_median_path_m": round(statistics.median(lengths), 1),
        "grid_median_ms": _ms(grid),
        "grid_p95_ms": _ms(grid, 0.95),
        "grid_no_check_median_ms": _ms(grid_nocheck),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 x 20 grid and 50 routes")
    print(json.dumps(run(parser.parse_args().quick), indent=2))

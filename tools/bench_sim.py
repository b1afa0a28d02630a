"""Benchmark of the SUMO bridge: per-step cost of the ego's SUMO calls (safety speed, moveToXY,
setSpeed) and of background traffic generation, on the Fig. 1 network (libsumo).

    /work/venv/bin/python tools/bench_sim.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import sumolib

from sumo_crossroads.network import fig1_net_path, load_network, shortest_route
from sumo_crossroads.sim.ego import EgoVehicle
from sumo_crossroads.sim.sumo import close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import background_traffic

sys.path.insert(0, str(Path(__file__).resolve().parent))
from example_libsumo import LaneCentreDriver  # noqa: E402


def _run(net_file, route, run_dir, routes=(), ego: bool = True) -> tuple[float, int]:
    """Wall time of the stepping loop (SUMO start excluded) and its number of steps."""
    sim = start_sumo(sumo_command(net_file, run_dir, routes=list(routes), fcd="none"))
    try:
        if ego:
            car = EgoVehicle(sim, "ego", route, LaneCentreDriver(sumolib.net.readNet(str(net_file), withInternal=True), route))
            t0 = time.perf_counter()
            steps = 0
            while car.step():
                sim.simulationStep()
                steps += 1
        else:
            sim.route.add("r_ref", list(route))
            sim.vehicle.add("ref", "r_ref", depart="now", departSpeed="3", departPos="2")
            sim.vehicle.setMaxSpeed("ref", 3.0)
            t0 = time.perf_counter()
            steps = 0
            sim.simulationStep()
            steps += 1
            while "ref" in sim.vehicle.getIDList():
                sim.simulationStep()
                steps += 1
        return time.perf_counter() - t0, steps
    finally:
        close_sumo(sim)


def run(quick: bool = False) -> dict:
    net_file = fig1_net_path()
    route = shortest_route(load_network(net_file), "r11", "r15").roads
    repeats = 1 if quick else 3
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t_gen = []
        for seed in range(repeats):
            t0 = time.perf_counter()
            bg = background_traffic(net_file, tmp, 200, seed=seed + 1, duration_s=200.0)
            t_gen.append(time.perf_counter() - t0)
        out["traffic_200_generation_s"] = min(t_gen)
        for label, routes in (("no_traffic", ()), ("traffic_200", (bg,))):
            ego = [_run(net_file, route, tmp, routes, ego=True) for _ in range(repeats)]
            ref = [_run(net_file, route, tmp, routes, ego=False) for _ in range(repeats)]
            t_ego, n_ego = min(ego)
            t_ref, n_ref = min(ref)
            out[f"{label}_ego_loop_s"] = t_ego
            out[f"{label}_ego_steps"] = n_ego
            out[f"{label}_sumo_driven_loop_s"] = t_ref
            out[f"{label}_sumo_driven_steps"] = n_ref
            out[f"{label}_ego_overhead_us_per_step"] = 1e6 * (t_ego / n_ego - t_ref / n_ref)
            out[f"{label}_ego_wall_ratio"] = (t_ego / n_ego) / (t_ref / n_ref)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repetition instead of best of three")
    args = parser.parse_args(argv)
    for key, value in run(args.quick).items():
        print(f"{key:45s} {value:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

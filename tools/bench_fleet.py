"""Mixed-traffic benchmark on the Fig. 1 network (libsumo, 0.05 s steps, sublane model):

- fleet_step_us_per_ego: the fleet's own cost per ego per step (EgoFleet.step's wall time over
  the egos it stepped; SUMO's simulationStep excluded) with 1, 10 and 100 egos driving at once.
  The egos start together at seeded places on the map's roads (every 30 m of each lane, a
  seeded choice) with seeded destinations, and the first `steps` steps are timed (all of them
  are still driving then). 1 ego is the single-ego figure the batch compares against; "1 among
  100" is one ego at the first of the same 100 places, the other 99 vehicles SUMO-driven on the
  same routes (the single ego in the traffic the 100 egos drive in).
- fleet_overhead_10pct_1000: loop wall time of a `run_scenario` run with 1000 background
  vehicles (over 500 s, on bench.py's 8 x 8 grid: Fig. 1 holds about 900), 10% of them MPC
  egos (`ego_share` 0.1), over the same number of steps
  with SUMO driving every vehicle (the same command line and background file, the main ego a
  SUMO vehicle on its plan, as bench_sim's baseline); SUMO's start-up excluded, the egos'
  set-up (driver, lane track, speed profile at their depart time) included. The CPU ratio is
  the process's CPU time over the same spans (the mixed run's drive_run, the SUMO-driven run's
  steps; both with SUMO's close); the planning before the loop is not in either. "Same speed":
  the SUMO-driven run again with the egos' vehicles capped at the egos' set speed (3 m/s: the
  egos slow the traffic behind them, and SUMO's own step costs more with more vehicles on the
  map), which leaves the fleet's own cost. Both SUMO-driven runs record the egos' vehicles in
  their fcd-output, as the mixed run records the egos (the same outputs). The pair is run again
  with the share's egos at the traffic's speed (`--share-speed` 13.89 m/s, the grid's limit):
  `fleet_overhead_10pct_1000_traffic_speed`.

    python tools/bench_fleet.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_sim  # noqa: E402
from sumo_crossroads.errors import CrossroadsError
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.sim import EgoFleet, attach_ego, simulation
from sumo_crossroads.sim import scenario
from sumo_crossroads.sim.mixed import EGOS_FILE
from sumo_crossroads.sim.scenario import RunConfig, run_scenario

EGO_COUNTS = (1, 10, 100)
TRAFFIC_SPEED_MPS = 13.89  # the overhead grid's speed limit: the share's egos driving as the vehicles they took over
OVERHEAD_GRID = 8
SUMO_ARGS = ("--step-length", "0.05", "--no-step-log", "--lateral-resolution", "0.8", "--seed", "1")


def _places(network, seed: int):
    """Seeded (origin, lane, depart_pos, destination) candidates: every 30 m of each lane."""
    rng = random.Random(seed)
    roads = sorted(network.roads)
    out = []
    for r in roads:
        edge = network.net.getEdge(network.road(r).edge_id)
        for lane in range(edge.getLaneNumber()):
            for pos in range(5, int(edge.getLength()) - 15, 30):
                out.append((r, lane, float(pos)))
    rng.shuffle(out)
    return [(r, lane, pos, rng.choice(roads)) for r, lane, pos in out]


def fleet_step_us(egos: int, steps: int = 400, seed: int = 1, batched: bool = True, vehicles: int | None = None) -> dict:
    """EgoFleet.step's wall time per ego and step with `egos` egos starting at once (see the
    module doc); also the number stepped on average and the SUMO step's own time. `vehicles`
    (default `egos`): that many vehicles at the seeded places, the first `egos` of them MPC egos
    and the others SUMO-driven on the same planned routes (the same traffic around the egos)."""
    network = load_network(fig1_net_path())
    vehicles = egos if vehicles is None else vehicles
    with simulation(["-n", str(fig1_net_path()), *SUMO_ARGS]) as sim:
        fleet = EgoFleet(sim, batched=batched)
        placed = 0
        for origin, lane, pos, dest in _places(network, seed):
            if placed == vehicles:
                break
            if dest == origin:
                continue
            try:
                ego = attach_ego(sim, f"e{placed}", origin, dest, depart_pos=pos, depart_lane=lane, network=network)
            except CrossroadsError:
                continue
            placed += 1
            if len(fleet) < egos:
                fleet.add(ego)
            else:  # SUMO drives it: the same vehicle, route and place, without the MPC
                sim.vehicle.setSpeedMode(ego.veh_id, 31)
                sim.vehicle.setSpeed(ego.veh_id, -1)
                sim.vehicle.setMaxSpeed(ego.veh_id, ego.params.set_speed_mps)
        for _ in range(2):  # SUMO inserts them; then their first step copies their reference tables into the batch
            sim.simulationStep()
            fleet.step()
        sumo_s = fleet_s = fleet_cpu_s = 0.0
        stepped = 0
        wall, cpu = time.perf_counter, time.thread_time
        for _ in range(steps):
            t0 = wall()
            sim.simulationStep()
            t1 = wall()
            n = sum(1 for e in fleet.active if e.departed)
            c1 = cpu()
            fleet.step()
            c2 = cpu()
            t2 = wall()
            sumo_s += t1 - t0
            fleet_s += t2 - t1
            fleet_cpu_s += c2 - c1
            stepped += n
        departed = sum(1 for e in fleet.egos if e.departed)
        in_sumo = len(sim.vehicle.getIDList())
    return {"egos": len(fleet), "vehicles": placed, "departed": departed, "in_sumo_at_end": in_sumo,
            "us_per_ego_step": 1e6 * fleet_s / max(stepped, 1), "cpu_us_per_ego_step": 1e6 * fleet_cpu_s / max(stepped, 1),
            "mean_egos_stepped": stepped / steps,
            "sumo_step_us": 1e6 * sumo_s / steps, "fleet_step_us": 1e6 * fleet_s / steps}


def overhead_network(size: int = OVERHEAD_GRID) -> tuple[Path, str, str]:
    """The overhead run's network (Fig. 1 holds about 900 vehicles: the cached size x size grid of
    bench.py) and the main ego's origin and destination on it (the first pair of roads, 3 apart in
    sorted order, that plans)."""
    from bench import cached_grid
    from sumo_crossroads.planning import plan

    net_file, _built = cached_grid(size)
    network = load_network(net_file)
    roads = sorted(network.roads)
    for a, b in zip(roads, roads[3 * size:]):
        try:
            plan(network, a, b)
        except CrossroadsError:
            continue
        return net_file, a, b
    raise CrossroadsError(f"no plannable route on {net_file}")


def overhead_10pct_1000(tmp: Path, vehicles: int = 1000, duration_s: float = 500.0, share: float = 0.1,
                        seed: int = 1, share_speed_mps: float | None = None) -> dict:
    """Loop wall time of the mixed run over the same steps with SUMO driving every vehicle (the
    same command line and background file; the main ego a SUMO vehicle on its plan, as in
    bench_sim), on the 8 x 8 grid of bench.py (two-lane roads; it holds about 3,200 vehicles)."""
    net_file, origin, destination = overhead_network()
    config = RunConfig(out_dir=str(tmp / "mixed"), net=str(net_file), origin=origin, destination=destination,
                       traffic=vehicles, traffic_duration_s=duration_s, seed=seed, figures=False, ego_share=share,
                       share_speed_mps=share_speed_mps)
    loop_cpu: list[float] = []
    real_drive_run = scenario.drive_run

    def drive_run(run, progress=None):  # the loop's CPU time: drive_run, SUMO's close included (as the wall time)
        c0 = time.process_time()
        try:
            return real_drive_run(run, progress)
        finally:
            loop_cpu.append(time.process_time() - c0)

    c0 = time.process_time()
    scenario.drive_run = drive_run
    try:
        result = run_scenario(config, progress=False)
    finally:
        scenario.drive_run = real_drive_run
    mixed_run_cpu_s = time.process_time() - c0  # this process: planning, SUMO (libsumo), the loop, the outputs
    mixed = result.metrics
    steps = mixed["steps"]
    with open(Path(config.out_dir) / EGOS_FILE, newline="") as fh:
        share = frozenset(row["id"] for row in csv.DictReader(fh))
    # the same outputs: the egos' vehicles in the fcd-output as the egos are (100 egos' fcd rows
    # are about 40 of the mixed run's 44 MB of fcd.xml, and SUMO writes them in its step)
    plain_cpu: list[float] = []
    plain_s = bench_sim._sumo_driven_loop_s(config, result.plan, tmp / "plain", steps, cpu=plain_cpu, fcd_ids=share)
    # the same traffic: the egos' vehicles SUMO-driven at the egos' set speed (3 m/s egos slow the
    # traffic behind them, and SUMO's own step costs more with more vehicles on the map at once)
    slow_cpu: list[float] = []
    slow_s = bench_sim._sumo_driven_loop_s(config, result.plan, tmp / "plain_slow", steps, cpu=slow_cpu, slow=share,
                                           fcd_ids=share)
    return {"mixed_loop_s": mixed["wall_time_loop_s"], "plain_loop_s": plain_s,
            "ratio": mixed["wall_time_loop_s"] / plain_s, "cpu_ratio": loop_cpu[0] / plain_cpu[0],
            "mixed_cpu_s": loop_cpu[0], "plain_cpu_s": plain_cpu[0], "mixed_run_cpu_s": mixed_run_cpu_s,
            "same_speed_loop_s": slow_s, "same_speed_cpu_s": slow_cpu[0], "same_speed_ratio": mixed["wall_time_loop_s"] / slow_s,
            "same_speed_cpu_ratio": loop_cpu[0] / slow_cpu[0],
            "steps": steps, "fleet": mixed["fleet"],
            "mixed_wall_s": mixed["wall_time_s"], "collisions_total": mixed["collisions_total"]}


def placement_floor(tmp: Path, vehicles: int = 1000, duration_s: float = 500.0, share: float = 0.1, seed: int = 1,
                    steps: int | None = None) -> dict:
    """The floor of fleet_overhead_10pct_1000 that placement alone sets: the overhead run's
    network and demand with SUMO driving every vehicle (`steps` steps, by default until the last
    has arrived), and again with the share's vehicles (a seeded choice, as `--ego-share` makes it)
    moved every step by moveToXY and setSpeed, as an ego is placed, to where SUMO had driven them
    in the first run (recorded by a third run): the same traffic with a fleet whose own control
    costs nothing. Returns the loop times (close included) and their ratio, the time in the
    placement calls per placed vehicle and step, and the arrivals of both runs (a placed vehicle
    whose last recorded step is before its arrival stays there: one fewer may arrive)."""
    from libsumo import constants as tc

    from sumo_crossroads.sim.ego import KEEP_ROUTE
    from sumo_crossroads.sim.mixed import choose
    from sumo_crossroads.sim.sumo import close_sumo, start_sumo, sumo_command
    from sumo_crossroads.sim.traffic import background_traffic

    net_file, _origin, _destination = overhead_network()
    tmp.mkdir(parents=True, exist_ok=True)
    routes = background_traffic(net_file, tmp, vehicles, seed=seed, duration_s=duration_s)
    placed = frozenset(d.veh_id for d in choose([routes], share, seed))

    variables = (tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED)

    def drive(name: str, steps: int | None, record: list | None = None, replay: list | None = None) -> dict:
        """`steps` steps (None: until every vehicle has arrived), recording or replaying the placed
        vehicles' positions."""
        (tmp / name).mkdir(exist_ok=True)
        sim = start_sumo(sumo_command(net_file, tmp / name, seed=seed, routes=[routes], fcd="none"))
        vehicle, simulation = sim.vehicle, sim.simulation
        live: set[str] = set()
        calls_s, moves, k, arrived = 0.0, 0, 0, 0
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            while (k < steps) if steps is not None else (k == 0 or simulation.getMinExpectedNumber() > 0):
                if replay is not None and k < len(replay):
                    a = time.perf_counter()
                    for veh_id, (x, y, angle, v) in replay[k].items():
                        if veh_id in live:  # as EgoVehicle._place: moveToXY on its route, then its speed
                            vehicle.moveToXY(veh_id, "", -1, x, y, angle, KEEP_ROUTE)
                            vehicle.setSpeed(veh_id, v)
                            moves += 1
                    calls_s += time.perf_counter() - a
                sim.simulationStep()
                k += 1
                arrived += simulation.getArrivedNumber()
                if record is None and replay is None:
                    continue
                for veh_id in simulation.getDepartedIDList():
                    if veh_id in placed:
                        live.add(veh_id)
                        if record is not None:
                            vehicle.subscribe(veh_id, variables)
                live.difference_update(simulation.getArrivedIDList())
                if record is not None:
                    record.append({veh_id: (r[tc.VAR_POSITION][0], r[tc.VAR_POSITION][1], r[tc.VAR_ANGLE], r[tc.VAR_SPEED])
                                   for veh_id, r in vehicle.getAllSubscriptionResults().items()})
        finally:
            close_sumo(sim)
        return {"loop_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "steps": k,
                "calls_s": calls_s, "moves": moves, "arrived": arrived}

    trace: list = []
    drive("record", steps, record=trace)
    steps = len(trace)  # both timed runs as many steps as the recorded one
    plain = drive("plain", steps)
    placed_run = drive("placed", steps, replay=trace[1:] + [{}])  # where it was after step k + 1, before it
    return {"plain_loop_s": plain["loop_s"], "placed_loop_s": placed_run["loop_s"],
            "ratio": placed_run["loop_s"] / plain["loop_s"], "cpu_ratio": placed_run["cpu_s"] / plain["cpu_s"],
            "steps": steps, "placed": len(placed), "moves": placed_run["moves"],
            "arrived_plain": plain["arrived"], "arrived_placed": placed_run["arrived"],
            "us_per_move": 1e6 * placed_run["calls_s"] / max(placed_run["moves"], 1),
            "calls_share": placed_run["calls_s"] / plain["loop_s"]}


def run(quick: bool = False, repeats: int | None = None, log=lambda msg: None) -> dict:
    """Raw samples (one per repeat) of the figures: the per-ego cost with 1, 10 and 100 egos
    alone on the map, and of 1 ego among 99 SUMO-driven vehicles at the same places; the
    overhead pairs. --quick: one run of 100 steps each, one overhead pair with 100 vehicles over
    60 s (the full: three runs of 400 steps, one pair with 1000 vehicles over 500 s)."""
    repeats = repeats if repeats is not None else (1 if quick else 3)
    steps = 100 if quick else 400
    fleet_step_us(10, 20)  # warm-up
    per_ego = {}
    for n, vehicles in ((1, 1), (10, 10), (100, 100), (1, 100)):
        key = str(n) if vehicles == n else f"{n}_among_{vehicles}"
        per_ego[key] = []
        for k in range(repeats):
            log(f"fleet, {n} egos among {vehicles} vehicles, run {k + 1}/{repeats}")
            per_ego[key].append(fleet_step_us(n, steps, vehicles=vehicles))
            log(f"  {per_ego[key][-1]['us_per_ego_step']:.1f} us per ego per step "
                f"(CPU {per_ego[key][-1]['cpu_us_per_ego_step']:.1f} us)")
    pairs = []
    vehicles, duration = (100, 60.0) if quick else (1000, 500.0)
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp:
        for k in range(1):  # one pair: the full one takes minutes (about 16,000 steps)
            log(f"fleet overhead, {vehicles} vehicles, run {k + 1}")
            pairs.append(overhead_10pct_1000(Path(tmp) / str(k), vehicles, duration))
            log(f"  ratio {pairs[-1]['ratio']:.3f} (CPU {pairs[-1]['cpu_ratio']:.3f}; the egos' vehicles at their set "
                f"speed: CPU {pairs[-1]['same_speed_cpu_ratio']:.3f})")
        log(f"fleet overhead, {vehicles} vehicles, the egos at the traffic's speed ({TRAFFIC_SPEED_MPS} m/s)")
        fast = [overhead_10pct_1000(Path(tmp) / "fast", vehicles, duration, share_speed_mps=TRAFFIC_SPEED_MPS)]
        log(f"  ratio {fast[-1]['ratio']:.3f} (CPU {fast[-1]['cpu_ratio']:.3f})")
        log(f"placement floor, {vehicles} vehicles, 10% placed by moveToXY where SUMO drove them")
        floor = [placement_floor(Path(tmp) / "floor", vehicles, duration)]
        log(f"  ratio {floor[-1]['ratio']:.3f} (CPU {floor[-1]['cpu_ratio']:.3f})")
    return {"fleet_step": per_ego, "overhead": pairs, "overhead_traffic_speed": fast, "placement_floor": floor,
            "overhead_vehicles": vehicles, "overhead_duration_s": duration, "steps": steps}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one run of 100 steps each, one overhead pair at 100 vehicles over 60 s")
    parser.add_argument("--egos", type=int, default=None, help="only the per-ego cost at this many egos")
    parser.add_argument("--vehicles", type=int, default=None,
                        help="with --egos: this many vehicles at the places, the ones beyond the egos SUMO-driven")
    parser.add_argument("--unbatched", action="store_true", help="with --egos: every driver alone")
    parser.add_argument("--floor", action="store_true",
                        help="only the placement floor of the overhead (with --quick: 100 vehicles over 60 s)")
    args = parser.parse_args(argv)
    if args.egos is not None:
        print(fleet_step_us(args.egos, batched=not args.unbatched, vehicles=args.vehicles))
        return 0
    if args.floor:
        with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp:
            f = placement_floor(Path(tmp), *((100, 60.0) if args.quick else (1000, 500.0)))
        print(f"placement floor: {f['ratio']:.3f} (CPU {f['cpu_ratio']:.3f}) ({f['placed_loop_s']:.1f} s / "
              f"{f['plain_loop_s']:.1f} s, {f['steps']} steps; {f['placed']} vehicles placed, {f['us_per_move']:.1f} us "
              f"per moveToXY + setSpeed, {f['calls_share']:.3f} of the SUMO-driven loop in those calls; "
              f"{f['arrived_plain']} and {f['arrived_placed']} vehicles arrived)")
        return 0
    r = run(args.quick, log=lambda msg: print(f"[bench_fleet] {msg}", file=sys.stderr, flush=True))
    for n, samples in r["fleet_step"].items():
        us = [s["us_per_ego_step"] for s in samples]
        cpu = [s["cpu_us_per_ego_step"] for s in samples]
        print(f"{n:>12} egos: {statistics.median(us):.1f} us per ego per step ({min(us):.1f}-{max(us):.1f}; CPU "
              f"{statistics.median(cpu):.1f}, {min(cpu):.1f}-{max(cpu):.1f}), "
              f"{samples[0]['mean_egos_stepped']:.0f} stepped on average, SUMO step {samples[0]['sumo_step_us']:.0f} us")
    for what, pairs in (("egos at 3 m/s", r["overhead"]), (f"egos at {TRAFFIC_SPEED_MPS} m/s", r["overhead_traffic_speed"])):
        for p in pairs:
            print(f"overhead ({r['overhead_vehicles']} vehicles, 10% egos, {what}): {p['ratio']:.3f} (CPU "
                  f"{p['cpu_ratio']:.3f}; same speed {p['same_speed_ratio']:.3f}, CPU {p['same_speed_cpu_ratio']:.3f}) "
                  f"({p['mixed_loop_s']:.1f} s / {p['plain_loop_s']:.1f} s, {p['steps']} steps; "
                  f"{p['fleet']['egos']} egos, {p['fleet']['arrived']} arrived, "
                  f"{p['fleet']['collisions_any_ego']} collisions involving an ego)")
    for f in r["placement_floor"]:
        print(f"placement floor ({r['overhead_vehicles']} vehicles, 10% placed where SUMO drove them): {f['ratio']:.3f} "
              f"(CPU {f['cpu_ratio']:.3f}; {f['us_per_move']:.1f} us per moveToXY + setSpeed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

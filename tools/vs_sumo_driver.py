"""The ego against SUMO's own driver: the same route, the same body and speed cap, among the same
background traffic (the run's background.rou.xml, with the run's SUMO --seed: the background's
speed factors and dawdling are SUMO's draws), each run in SUMO from t = 0; reports the
travel-time ratio ego / SUMO driver.

    python tools/vs_sumo_driver.py --net NET FROM TO [--traffic 80] [--seed 1] [--speed 3]
    python tools/vs_sumo_driver.py --net NET --random 10 [--route-seed 7] [--json out.json]
    python tools/vs_sumo_driver.py --networks --random 6 --json eval.json   # the evaluation set

Networks whose lights are meant to be switched by hand (phases of 1000 s and more, as SUMO's game
networks) get every phase cut to --max-phase-s (30 s) by an additional file, in both runs.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import math
import random
import statistics
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import sumolib

from sumo_crossroads.cli import _Parser
from sumo_crossroads.control import VehicleParams
from sumo_crossroads.control.vehicle import front_offset_m, vehicle_model
from sumo_crossroads.errors import CrossroadsError, NetworkError, NoRouteError
from sumo_crossroads.network import load_network
from sumo_crossroads.sim.contact import BodyContacts
from sumo_crossroads.sim.safety import SpeedParams
from sumo_crossroads.sim.scenario import RunConfig, run_scenario
from sumo_crossroads.sim.sumo import close_sumo, internal_lane_junction, start_sumo, sumo_command

REF_ID = "sumo_driver"


def cut_phases_file(net_file: str, out_dir: Path, max_phase_s: float = 30.0) -> Path | None:
    """An additional file giving each traffic light one program that runs the phases of all its
    programs in turn (hand-switched game networks give some links green only in another
    program), each phase cut to max_phase_s; None when no light has a longer phase."""
    net = sumolib.net.readNet(net_file, withPrograms=True)
    rows, long_phases = [], False
    for tls in net.getTrafficLights():
        phases = []
        for _pid, program in sorted(tls.getPrograms().items()):
            for ph in program.getPhases():
                long_phases |= float(ph.duration) > max_phase_s
                if float(ph.duration) > 0:
                    phases.append(f'        <phase duration="{min(float(ph.duration), max_phase_s):g}" state="{ph.state}"/>')
        if not phases:
            continue
        rows.append(f'    <tlLogic id="{tls.getID()}" type="static" programID="cut" offset="0">\n'
                    + "\n".join(phases) + "\n    </tlLogic>")
    if not long_phases:
        return None
    out = out_dir / "cut_phases.add.xml"
    out.write_text("<additional>\n" + "\n".join(rows) + "\n</additional>\n")
    return out


class SumoDrive(NamedTuple):
    """SUMO's driver's run: its travel time [s] (None when it did not arrive within the time
    allowed, or SUMO teleported it out of a jam on the way: then its time is not a drive's), and
    the other vehicles it touched: its collisions in SUMO's own check (junctions included) and
    its body overlaps in junctions (sim.contact.BodyContacts, as the ego's are counted). SUMO's drivers at an unregulated
    junction brake for no one on another internal lane: a time bought by driving through a car
    is no drive a safe driver could match."""

    time_s: float | None
    touched: int


def sumo_driver_time(net_file: str, run_dir: Path, edges: list[str], depart_lane: int, depart_pos: float,
                     speed_mps: float, extra: tuple[str, ...], max_time_s: float, seed: int) -> SumoDrive:
    """SUMO's driver (the ego's body, max speed = the cap) on `edges` among the run's background
    traffic (run_dir/background.rou.xml, if there is one), with the ego run's SUMO `seed` (the
    background's speed factors and dawdling are SUMO's draws): its time and the vehicles it
    touched (SumoDrive)."""
    body, limits = VehicleParams(), SpeedParams(set_speed_mps=speed_mps)
    with tempfile.TemporaryDirectory() as tmp:
        routes = [str(run_dir / "background.rou.xml")] if (run_dir / "background.rou.xml").exists() else []
        sim = start_sumo(sumo_command(net_file, tmp, seed=seed, routes=routes, fcd="none", extra=extra))
        try:
            sim.vehicletype.copy("DEFAULT_VEHTYPE", "ref")
            sim.vehicletype.setLength("ref", body.length_m)
            sim.vehicletype.setWidth("ref", body.width_m)
            sim.vehicletype.setMinGap("ref", limits.min_gap_m)
            sim.vehicletype.setAccel("ref", limits.accel_mps2)
            sim.vehicletype.setDecel("ref", limits.decel_mps2)
            sim.vehicletype.setMaxSpeed("ref", speed_mps)
            sim.route.add("ref_route", edges)
            sim.vehicle.add(REF_ID, "ref_route", typeID="ref", depart="now", departLane=str(depart_lane),
                            departPos=repr(depart_pos), departSpeed="0")
            inner: dict[str, list[str]] = {}
            for lane in sim.lane.getIDList():
                if lane[:1] == ":":
                    inner.setdefault(internal_lane_junction(lane), []).append(lane)
            watch = BodyContacts(sim, REF_ID, body.length_m, body.width_m, lambda j: inner.get(j, ()))
            touched: set[str] = set()
            while sim.simulation.getTime() < max_time_s:
                sim.simulationStep()
                touched.update(c.victim if c.collider == REF_ID else c.collider
                               for c in sim.simulation.getCollisions() if REF_ID in (c.collider, c.victim))
                touched.update(c["foe"] for c in watch.contacts)
                if REF_ID in sim.simulation.getStartingTeleportIDList():
                    return SumoDrive(None, len(touched))
                if REF_ID in sim.simulation.getArrivedIDList():
                    return SumoDrive(float(sim.simulation.getTime()), len(touched))
                if REF_ID in sim.vehicle.getIDList():
                    watch.check(sim.simulation.getTime(), sim.vehicle.getLaneID(REF_ID),
                                sim.vehicle.getLanePosition(REF_ID))
            return SumoDrive(None, len(touched))
        finally:
            close_sumo(sim)


def one_run(job: dict) -> dict:
    """The ego's run and SUMO's driver's on the same route and background (a process each)."""
    out = Path(job["out"])
    out.mkdir(parents=True, exist_ok=True)
    extra = ()
    cut = cut_phases_file(job["net"], out, job["max_phase_s"]) if job["net"] else None
    if cut is not None:
        extra = ("--additional-files", str(cut))
    cfg = RunConfig(origin=job["from"], destination=job["to"], net=job["net"], out_dir=str(out),
                    traffic=job["traffic"], seed=job["seed"], speed_mps=job["speed"], figures=False,
                    sumo_args=extra)
    row = {k: job[k] for k in ("net", "from", "to", "traffic", "seed")}
    try:
        m = run_scenario(cfg, progress=False).metrics
    except Exception as exc:  # noqa: BLE001 - a refusal or a SUMO error is a failed run
        return {**row, "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    ego_time = m["sim_time_s"] if m["reached_destination"] else None
    plan = json.loads((out / "plan.json").read_text())
    lane = plan["lane_plan"][0]["entry_lane"]
    ref = SumoDrive(None, 0) if not job.get("reference", True) else sumo_driver_time(str(cfg.net_path), out, plan["route"]["edges"], lane,
                           min(plan["depart_pos"] + front_offset_m(vehicle_model(cfg.model, cfg.vehicle), cfg.vehicle), 1e9),
                           job["speed"], extra, 3.0 * (ego_time or m["sim_time_s"]) + 300.0, job["seed"])
    return {**row, "ok": bool(m["reached_destination"] and m["collisions_ego"] == 0
                              and m.get("max_abs_lateral_error_m", 1e9) <= 0.4),
            "arrived": m["reached_destination"], "collisions_ego": m["collisions_ego"],
            "max_abs_lateral_error_m": m.get("max_abs_lateral_error_m"), "ego_time_s": ego_time,
            "sumo_driver_time_s": ref.time_s, "sumo_driver_touched": ref.touched,
            "ratio": (ego_time / ref.time_s) if ego_time and ref.time_s else None,
            "stopped_time_by_reason_s": m.get("stopped_time_by_reason_s"), "stuck": m.get("stuck"),
            "sumo_teleports": m.get("sumo_teleports"),
            "jump_warnings": _jump_warnings(out / "sumo.log")}


def _jump_warnings(log: Path) -> int:
    if not log.exists():
        return 0
    return sum(1 for ln in log.read_text(errors="replace").splitlines() if "'ego' moved by TraCI" in ln)


def random_pairs(net_file: str, count: int, seed: int) -> list[tuple[str, str]]:
    """Seeded random pairs of passenger roads with a passenger route between them (sumolib's
    router with vClass passenger: what SUMO's own vehicle could drive); fewer than `count` where
    100 * count draws do not find them. Raises NetworkError (a missing or malformed file, fewer
    than two roads passenger cars may drive) or NoRouteError (no draw has a route)."""
    network = load_network(net_file)
    net = network.net
    roads = sorted(r for r, road in network.roads.items() if net.getEdge(road.edge_id).allows("passenger"))
    if count > 0 and len(roads) < 2:
        raise NetworkError(f"{net_file}: random pairs need two roads that passenger cars may drive, it has {len(roads)}")
    rng, pairs, tries = random.Random(seed), [], 0
    while len(pairs) < count and tries < 100 * count:
        tries += 1
        a, b = rng.sample(roads, 2)
        _edges, cost = net.getShortestPath(net.getEdge(network.road(a).edge_id), net.getEdge(network.road(b).edge_id),
                                           vClass="passenger")
        if cost is None or not math.isfinite(cost):
            continue
        pairs.append((a, b))
    if count > 0 and not pairs:
        raise NoRouteError(f"{net_file}: no passenger route between any of {tries} random pairs of its roads")
    return pairs


def run_jobs(jobs: list[dict], workers: int) -> list[dict]:
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=1) as pool:
        return pool.map(one_run, jobs, chunksize=1)


def summarise(rows: list[dict]) -> dict:
    ratios = [r["ratio"] for r in rows if r.get("ratio")]
    return {"runs": len(rows), "ok": sum(r["ok"] for r in rows),
            "ok_rate": sum(r["ok"] for r in rows) / max(len(rows), 1),
            "median_ratio": statistics.median(ratios) if ratios else None,
            "max_ratio": max(ratios) if ratios else None,
            "ratios_above_1.3": sum(1 for x in ratios if x > 1.3),
            # (of those, the runs where SUMO's driver drove into or through another vehicle)
            "ratios_above_1.3_sumo_driver_touched": sum(
                1 for r in rows if (r.get("ratio") or 0.0) > 1.3 and r.get("sumo_driver_touched")),
            "jump_warnings": sum(r.get("jump_warnings", 0) for r in rows),
            "runs_with_jump_warnings": sum(1 for r in rows if r.get("jump_warnings")),
            "failures": _failures(rows)}


def _failures(rows: list[dict]) -> dict:
    """Failed runs by the first reason: refused (no plan, or SUMO refused), not arrived,
    collision, lateral error above 0.4 m."""
    out = {"refused": 0, "not_arrived": 0, "collision": 0, "error_above_0.4m": 0}
    for r in rows:
        if r["ok"]:
            continue
        if r.get("error"):
            out["refused"] += 1
        elif not r.get("arrived"):
            out["not_arrived"] += 1
        elif r.get("collisions_ego"):
            out["collision"] += 1
        else:
            out["error_above_0.4m"] += 1
    return out


def evaluation_networks(work: Path) -> list[str]:
    """SUMO's example networks with passenger roads (game grids and OSM cities, a RiLSA real-world
    scenario) and seeded netgenerate networks (random, spider, two-lane grid) built into `work`."""
    from sumo_crossroads.network.build import build_netgenerate_grid, build_random, build_spider, sumo_example_networks

    game = sumo_example_networks()
    nets = [game / "grid6/grid6.net.xml", game / "square/square.net.xml", game / "DRT/osm.net.xml",
            game / "A10KW/osm.net.xml", game / "bs3d/bs.net.xml",
            game.parent / "sumolib/scenario/scenarios/RealWorld/RiLSA_example3/rilsa3.net.xml"]
    work.mkdir(parents=True, exist_ok=True)
    nets += [build_random(work, seed=5), build_spider(work, arms=6, circles=3),
             build_netgenerate_grid(work, number=5, lanes=2)]
    return [str(n) for n in nets]


def main(argv=None) -> int:
    ap = _Parser(description=__doc__.split("\n\n")[0])  # (road ids such as -E0 are arguments)
    ap.add_argument("--net", help="a .net.xml (or .net.xml.gz)")
    ap.add_argument("--networks", action="store_true", help="the evaluation set (SUMO's examples, netgenerate)")
    ap.add_argument("pair", nargs="*", help="FROM TO [FROM TO ...] (or use --random)")
    ap.add_argument("--random", type=int, default=0, metavar="N",
                    help="N seeded random routable passenger pairs per network instead of FROM TO")
    ap.add_argument("--route-seed", type=int, default=7, help="seed of the random pairs (default 7)")
    ap.add_argument("--traffic", type=int, default=80, metavar="N",
                    help="background vehicles of each run, from SUMO's randomTrips (default 80)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the background traffic and of SUMO in both runs (default 1)")
    ap.add_argument("--speed", type=float, default=3.0, metavar="V",
                    help="the speed cap [m/s] of both the ego and SUMO's driver (default 3)")
    ap.add_argument("--max-phase-s", type=float, default=30.0, metavar="S",
                    help="traffic light phases longer than S s are cut to S s (the game networks' lights are "
                         "switched by hand, with 10000 s phases; default 30)")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel processes (default 2)")
    ap.add_argument("--out", default="vs_sumo_runs", metavar="DIR",
                    help="each run's outputs go to a directory under DIR (default vs_sumo_runs)")
    ap.add_argument("--json", help="write the rows and the summary here")
    args = ap.parse_args(argv)
    if bool(args.net) == args.networks:
        print("error: give --net NET or --networks", file=sys.stderr)
        return 2
    nets = evaluation_networks(Path(args.out) / "networks") if args.networks else [args.net]
    jobs = []
    for k, net in enumerate(nets):
        try:
            pairs = (list(zip(args.pair[::2], args.pair[1::2])) if len(args.pair) % 2 == 0 else [tuple(args.pair)]
                     ) if args.pair else random_pairs(net, args.random, args.route_seed)
        except CrossroadsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not pairs or any(len(p) != 2 for p in pairs):
            print("error: give FROM TO or --random N", file=sys.stderr)
            return 2
        jobs += [{"net": net, "from": a, "to": b, "traffic": args.traffic, "seed": args.seed, "speed": args.speed,
                  "max_phase_s": args.max_phase_s,
                  "out": str(Path(args.out) / f"{k:02d}_{Path(net).name.split('.')[0]}_{i:03d}_{a}_{b}".replace("/", "_"))}
                 for i, (a, b) in enumerate(pairs)]
    rows = run_jobs(jobs, args.workers)
    summary = summarise(rows)
    summary["per_network"] = {net: summarise([r for r in rows if r["net"] == net]) for net in nets}
    report(rows, summary, args.json)
    return 0


def report(rows: list[dict], summary: dict, json_file: str | None) -> None:
    """Each row and then the summary as a JSON line on stdout, and both to `json_file` if given."""
    for r in rows:
        print(json.dumps(r))
    print(json.dumps(summary))
    if json_file:
        Path(json_file).write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    sys.exit(main())

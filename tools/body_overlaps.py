"""Body overlaps of the ego with any vehicle, from a replay with every vehicle's fcd: an
independent look at collisions, which SUMO's collision check does not see everywhere (none
between the internal lanes of an unregulated junction, which are no foes; none from a
lane-changing car's angle in the sublane model). Each run is driven again with fcd for all
vehicles; each step the ego's body and those of the vehicles within 10 m are compared as
rectangles (sim.contact); the run's least gap is reported (< 0: overlapping, by that depth).

    python tools/body_overlaps.py --net NET FROM TO [FROM TO ...] [--seed 1]
    python tools/body_overlaps.py --net NET --random 10 [--route-seed 7] [--json out.json]

The background vehicles are taken at SUMO's default car size (5 m x 1.8 m, randomTrips' vType).
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vs_sumo_driver import cut_phases_file, random_pairs, report  # noqa: E402

from sumo_crossroads.cli import _Parser  # noqa: E402
from sumo_crossroads.control import VehicleParams  # noqa: E402
from sumo_crossroads.errors import CrossroadsError  # noqa: E402
from sumo_crossroads.sim.contact import body_corners, separation_m  # noqa: E402
from sumo_crossroads.sim.scenario import EGO_ID, RunConfig, run_scenario  # noqa: E402

_NEAR_M = 10.0  # front bumpers farther apart than this are not compared (no car is longer)
_BG_BODY_M = (5.0, 1.8)


def least_gap(fcd_file: Path, ego_body: tuple[float, float]) -> tuple[float, str, float]:
    """(least gap [m], the vehicle, the time) between the ego and any vehicle over fcd_file."""
    worst = (float("inf"), "", float("nan"))
    for _event, step in ET.iterparse(fcd_file):
        if step.tag != "timestep":
            continue
        vehicles = {v.get("id"): v for v in step}
        ego = vehicles.get(EGO_ID)
        if ego is not None:
            ex, ey = float(ego.get("x")), float(ego.get("y"))
            body = body_corners(ex, ey, float(ego.get("angle")), *ego_body)
            for vid, v in vehicles.items():
                x, y = float(v.get("x")), float(v.get("y"))
                if vid == EGO_ID or (x - ex) ** 2 + (y - ey) ** 2 > _NEAR_M ** 2:
                    continue
                gap = separation_m(body, body_corners(x, y, float(v.get("angle")), *_BG_BODY_M))
                if gap < worst[0]:
                    worst = (gap, vid, float(step.get("time")))
        step.clear()
    return worst


def one_run(job: dict) -> dict:
    out = Path(job["out"])
    out.mkdir(parents=True, exist_ok=True)
    cut = cut_phases_file(job["net"], out, job["max_phase_s"])
    cfg = RunConfig(origin=job["from"], destination=job["to"], net=job["net"], out_dir=str(out), traffic=job["traffic"],
                    seed=job["seed"], speed_mps=job["speed"], figures=False, fcd="all",
                    sumo_args=("--additional-files", str(cut)) if cut is not None else ())
    row = {k: job[k] for k in ("net", "from", "to", "seed")}
    try:
        m = run_scenario(cfg, progress=False).metrics
    except Exception as exc:  # noqa: BLE001 - a refusal or a SUMO error: no replay
        return {**row, "error": f"{type(exc).__name__}: {exc}"}
    body = VehicleParams()
    gap, foe, t = least_gap(out / "fcd.xml", (body.length_m, body.width_m))
    (out / "fcd.xml").unlink()  # (large)
    return {**row, "arrived": m["reached_destination"], "collisions_ego": m["collisions_ego"],
            "least_gap_m": round(gap, 3), "foe": foe, "time": t}


def main(argv=None) -> int:
    ap = _Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--net", required=True, help="a .net.xml (or .net.xml.gz)")
    ap.add_argument("pair", nargs="*", help="FROM TO [FROM TO ...] (or use --random)")
    ap.add_argument("--random", type=int, default=0, metavar="N", help="N seeded random routable passenger pairs")
    ap.add_argument("--route-seed", type=int, default=7, help="seed of the random pairs (default 7)")
    ap.add_argument("--traffic", type=int, default=80, metavar="N", help="background vehicles (default 80)")
    ap.add_argument("--seed", type=int, action="append", help="seed of the background traffic, repeatable (default 1)")
    ap.add_argument("--speed", type=float, default=3.0, metavar="V", help="the ego's speed cap [m/s] (default 3)")
    ap.add_argument("--max-phase-s", type=float, default=30.0, metavar="S",
                    help="traffic light phases longer than S s are cut to S s (default 30)")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel processes (default 2)")
    ap.add_argument("--out", default="overlap_runs", metavar="DIR", help="run directories go here (default overlap_runs)")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    if args.pair and len(args.pair) % 2:
        print("error: give FROM TO pairs", file=sys.stderr)
        return 2
    try:
        pairs = list(zip(args.pair[::2], args.pair[1::2])) if args.pair else random_pairs(args.net, args.random, args.route_seed)
    except CrossroadsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not pairs:
        print("error: give FROM TO or --random N", file=sys.stderr)
        return 2
    jobs = [{"net": args.net, "from": a, "to": b, "traffic": args.traffic, "seed": s, "speed": args.speed,
             "max_phase_s": args.max_phase_s, "out": str(Path(args.out) / f"{a}_{b}_{s}".replace("/", "_"))}
            for s in (args.seed or [1]) for a, b in pairs]
    with mp.get_context("spawn").Pool(args.workers, maxtasksperchild=1) as pool:
        rows = pool.map(one_run, jobs, chunksize=1)
    gaps = [r["least_gap_m"] for r in rows if "least_gap_m" in r]
    report(rows, {"runs": len(rows), "replayed": len(gaps), "overlapping": sum(g < 0 for g in gaps),
                  "collisions_ego": sum(r.get("collisions_ego") or 0 for r in rows),
                  "least_gap_m": min(gaps, default=None)}, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())

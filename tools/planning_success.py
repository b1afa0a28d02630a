"""Planning success rate per network: random (origin, destination) road pairs routable for a
passenger car (turnaround routes included), each either planned with the path properties of
tests/planning_properties.check_plan (curvature and sharpness bounds, heading against the
integrated curvature, position against the integrated heading, corridor: written independently
of the planner) or refused with a PlanningError, tallied by reason; anything else (another
exception, a plan without the properties) is a defect. Networks: generated grids, seeded
netgenerate --rand, --spider (with turnarounds) and 3-lane --grid networks, and every SUMO example
network with passenger roads (the installed sumo package's tools/game and
tools/sumolib/scenario folders, .net.xml and .net.xml.gz).

    /work/venv/bin/python tools/planning_success.py                 # 200 pairs each, seed 7
    /work/venv/bin/python tools/planning_success.py --pairs 50 --network A10KW/osm.net.xml
"""

from __future__ import annotations

import argparse
import json
import random
import re
import sys
import tempfile
from collections import Counter
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from planning_properties import check_plan  # noqa: E402

from sumo_crossroads.errors import NoRouteError, PlanningError  # noqa: E402
from sumo_crossroads.network import (build_grid, build_netgenerate_grid, build_random, build_spider,  # noqa: E402
                                     load_network, sumo_example_networks)
from sumo_crossroads.planning import PlannerParams, plan  # noqa: E402
from sumo_crossroads.planning.lanes import drivable_lanes  # noqa: E402

SPIDERS = ((5, 3), (7, 2))
RANDOM_SEEDS = (1, 2, 3)

_REASONS = (  # (pattern in the PlanningError message, reason)
    ("leaves the lanes", "path left the lanes"),
    ("too short", "road too short"),
    ("of straight lane for", "road too short"),
    ("no straight stretch", "lanes not parallel"),
    ("turnaround from road", "turnaround does not fit"),
    ("hairpin", "hairpin"),
    ("may not use", "lane closed to the class"),
    ("connects to road", "no connection for the class"),
    ("departure position", "departure"),
)


def reason(message: str) -> str:
    """A short failure category for a PlanningError message."""
    for pattern, name in _REASONS:
        if pattern in message:
            return name
    return re.sub(r"[-\w.#:]+ ", "", message, count=1)[:60]


def example_networks() -> dict:
    """name -> file of every SUMO example network (tools/game/*/, tools/sumolib/scenario/**)."""
    tools = sumo_example_networks().parent
    out = {}
    for folder in (tools / "game", tools / "sumolib" / "scenario"):
        for f in sorted(folder.rglob("*.net.xml*")):
            if f.name.endswith((".net.xml", ".net.xml.gz")):
                out[str(f.relative_to(folder.parent))] = f
    return out


def networks(out_dir: Path, random_seeds: tuple[int, ...] = RANDOM_SEEDS) -> dict:
    """name -> network file for the whole sweep (networks without passenger roads are dropped
    by `run`); `random_seeds`: the netgenerate --rand seeds."""
    nets = {"grid 3x5": build_grid(out_dir / "g35", 3, 5),
            "grid 2x2, 3 lanes, 60 m": build_grid(out_dir / "g22", 2, 2, length=60.0, lanes=3),
            "netgenerate grid 4x4, 3 lanes": build_netgenerate_grid(out_dir, 4, 100.0, 3)}
    for arms, circles in SPIDERS:
        nets[f"spider {arms} arms x {circles} circles"] = build_spider(out_dir, arms, circles, turnarounds=True)
    for seed in random_seeds:
        nets[f"netgenerate rand seed {seed}"] = build_random(out_dir, seed)
    nets.update(example_networks())
    return nets


def sweep(network, pairs: int, seed: int, params: PlannerParams = PlannerParams()) -> dict:
    """{'planned', 'failed', 'reasons': Counter, 'broken': [...]} over `pairs` routable pairs;
    'broken' lists routes that raised anything else or planned a path without the properties."""
    rng = random.Random(seed)
    names = sorted(r for r in network.roads if drivable_lanes(network, r))
    planned = failed = 0
    reasons: Counter = Counter()
    broken = []
    refusals = []
    draws = 0
    while planned + failed + len(broken) < pairs and draws < 50 * pairs:
        draws += 1
        origin, destination = rng.sample(names, 2)
        try:
            p = plan(network, origin, destination, params)
        except NoRouteError:
            continue
        except PlanningError as exc:
            failed += 1
            reasons[reason(str(exc))] += 1
            refusals.append(f"{origin}->{destination}: {exc}")
            continue
        except Exception as exc:  # noqa: BLE001 - reported as a defect, not a refusal
            broken.append(f"{origin}->{destination}: {type(exc).__name__}: {exc}")
            continue
        try:
            check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
        except AssertionError as exc:
            broken.append(f"{origin}->{destination}: property: {str(exc)[:200]}")
            continue
        planned += 1
    return {"planned": planned, "failed": failed, "reasons": reasons, "broken": broken, "refusals": refusals}


def run(pairs: int = 200, seed: int = 7, only: tuple[str, ...] = (), reroutes: int = PlannerParams().reroutes,
        random_seeds: tuple[int, ...] = RANDOM_SEEDS) -> dict:
    """name -> sweep result for each network (all, or those whose name contains one of `only`)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in networks(Path(tmp), random_seeds).items():
            if only and not any(o in name or o in str(path) for o in only):
                continue
            network = load_network(path)
            if len([r for r in network.roads if drivable_lanes(network, r)]) < 2:
                continue  # no passenger roads (rail, hiking paths)
            out[name] = sweep(network, pairs, seed, PlannerParams(reroutes=reroutes))
    return out


def table(results: dict) -> str:
    lines = [f"{'network':<58} {'pairs':>5} {'planned':>8} {'defective':>9}  refused by reason"]
    totals = Counter()
    for name, r in results.items():
        total = r["planned"] + r["failed"] + len(r["broken"])
        rate = 100.0 * r["planned"] / total if total else 0.0
        why = ", ".join(f"{k} {v}" for k, v in r["reasons"].most_common())
        totals.update(pairs=total, planned=r["planned"], broken=len(r["broken"]))
        lines.append(f"{name:<58} {total:5d} {rate:7.1f}% {len(r['broken']):9d}  {why}")
    rate = 100.0 * totals["planned"] / totals["pairs"] if totals["pairs"] else 0.0
    lines.append(f"{'all':<58} {totals['pairs']:5d} {rate:7.1f}% {totals['broken']:9d}")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=200, help="routable pairs per network (default 200)")
    parser.add_argument("--seed", type=int, default=7, help="random seed of the pairs (default 7)")
    parser.add_argument("--network", action="append", default=[],
                        help="only networks whose name or file contains this (repeatable)")
    parser.add_argument("--reroutes", type=int, default=PlannerParams().reroutes,
                        help="PlannerParams.reroutes: other routes plan() may try (default %(default)s; 0: none)")
    parser.add_argument("--rand-seed", type=int, action="append", default=[],
                        help="netgenerate --rand seed (repeatable; default %s)" % ", ".join(map(str, RANDOM_SEEDS)))
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--refusals", action="store_true", help="also print every refusal's message")
    args = parser.parse_args()
    res = run(args.pairs, args.seed, tuple(args.network), args.reroutes, tuple(args.rand_seed) or RANDOM_SEEDS)
    if args.json:
        print(json.dumps({k: {**v, "reasons": dict(v["reasons"])} for k, v in res.items()}, indent=2))
    else:
        print(table(res))
        for name, r in res.items():
            for b in r["broken"][:5]:
                print(f"defective on {name}: {b}")
            if args.refusals:
                for b in r["refusals"]:
                    print(f"refused on {name}: {b}")

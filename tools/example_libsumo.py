"""Drive the MPC ego inside a plain libsumo loop on any network, e.g.

    netgenerate --grid --grid.number 4 --grid.length 100 --no-turnarounds -o /tmp/grid.net.xml
    python tools/example_libsumo.py /tmp/grid.net.xml A0A1 D3D2 --traffic 60

The planner gives the route and the continuous-curvature path, MpcDriver tracks it, EgoVehicle
places it with moveToXY each step; the user's own TraCI calls sit beside `ego.step()` in the loop
(here: counting the vehicles the ego meets). Outputs (fcd.xml, collisions.xml, the background
route file) go into --out.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from sumo_crossroads.errors import CrossroadsError
from sumo_crossroads.network import load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim import EgoVehicle, background_traffic, close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.driver import MpcDriver
from sumo_crossroads.sim.scenario import lane_changes_of, read_collisions
from sumo_crossroads.sim.sumo import COLLISION_FILE


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("net", help="SUMO .net.xml")
    parser.add_argument("origin", help="departure edge")
    parser.add_argument("destination", help="destination edge")
    parser.add_argument("--traffic", type=int, default=60, help="background vehicles (default 60)")
    parser.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    parser.add_argument("--out", default=None, help="output directory (default: a new temporary one)")
    args = parser.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="sumo-crossroads-example-")
    try:
        network = load_network(args.net)
        p = plan(network, args.origin, args.destination)
        routes = [background_traffic(args.net, out, args.traffic, seed=args.seed)] if args.traffic else []
        sim = start_sumo(sumo_command(args.net, out, seed=args.seed, routes=routes))
    except (CrossroadsError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    met = set()
    try:
        ego = EgoVehicle(sim, "ego", p.edges, MpcDriver(p.path, "paper", lane_changes=lane_changes_of(p)))
        while True:
            sim.simulationStep()
            leader = sim.vehicle.getLeader("ego", 50.0) if "ego" in sim.vehicle.getIDList() else None
            if leader and leader[0]:
                met.add(leader[0])  # the user's own TraCI calls, beside the ego's
            if not ego.step():
                break
        t = sim.simulation.getTime()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except CrossroadsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        close_sumo(sim)
    total, involving, _ = read_collisions(Path(out) / COLLISION_FILE)
    print(f"ego {args.origin} -> {args.destination}: {p.path.length:.1f} m in {t:.1f} s, arrived {ego.arrived}, "
          f"followed {len(met)} vehicles, collisions involving the ego {involving} (all: {total}); outputs in {out}")
    return 0 if ego.arrived and not involving else 1


if __name__ == "__main__":
    sys.exit(main())

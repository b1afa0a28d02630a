"""Drive an ego with sumo_crossroads.sim inside a plain libsumo loop on any network, e.g.

    netgenerate --grid --grid.number 4 --grid.length 100 --no-turnarounds -o /tmp/grid.net.xml
    /work/venv/bin/python tools/example_libsumo.py /tmp/grid.net.xml A0A1 D3D2 --traffic 60

The ego follows the lane centre lines of the shortest route (a stand-in driver: the package's
planner + MPC driver plugs in the same way) among seeded background traffic; the user's own TraCI
calls sit beside `ego.step()` in the loop.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import sumolib

from sumo_crossroads.errors import CrossroadsError
from sumo_crossroads.sim.ego import EgoState, EgoVehicle
from sumo_crossroads.sim.sumo import COLLISION_FILE, close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import background_traffic


class LaneCentreDriver:
    """Guiding point on the lane centre lines of `edges` (first connection at each junction),
    advanced by v dt each step: the Driver interface (length, start(), step(state, v, dt))."""

    def __init__(self, net: sumolib.net.Net, edges):
        pts = []
        conn = None
        for a, b in zip(edges, edges[1:]):
            conn = net.getEdge(a).getConnections(net.getEdge(b))[0]
            lanes = [conn.getFromLane()] + ([net.getLane(conn.getViaLaneID())] if conn.getViaLaneID() else [])
            pts += [p for lane in lanes for p in lane.getShape()]
        pts += list(conn.getToLane().getShape() if conn else net.getEdge(edges[0]).getLane(0).getShape())
        p = np.array(pts)
        p = p[np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-6]]
        seg = np.diff(p, axis=0)
        self.x, self.y = p[:, 0].tolist(), p[:, 1].tolist()
        self.s = np.r_[0.0, np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))].tolist()
        self.heading = np.arctan2(seg[:, 1], seg[:, 0]).tolist()
        self.length = self.s[-1] - 1.0
        self.i = 0

    def start(self) -> EgoState:
        return self._at(2.0)

    def _at(self, s: float) -> EgoState:
        i = self.i
        while self.s[i + 1] < s:
            i += 1
        self.i = i
        u, th = s - self.s[i], self.heading[i]
        return EgoState(self.x[i] + u * math.cos(th), self.y[i] + u * math.sin(th), th, s)

    def step(self, state: EgoState, v: float, dt: float) -> EgoState:
        return self._at(min(state.s + v * dt, self.length))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("net", help="SUMO .net.xml file")
    parser.add_argument("origin", help="edge id where the ego departs")
    parser.add_argument("destination", help="edge id where the ego arrives")
    parser.add_argument("--traffic", type=int, default=50, help="background vehicles (default 50)")
    parser.add_argument("--seed", type=int, default=42, help="seed for traffic and SUMO (default 42)")
    parser.add_argument("--run-dir", help="output folder (default: a new temporary folder)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix="example-"))
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        net = sumolib.net.readNet(args.net, withInternal=True)
        for edge in (args.origin, args.destination):
            if not net.hasEdge(edge):
                raise CrossroadsError(f"unknown edge {edge!r} in {args.net}")
        edges, _cost = net.getShortestPath(net.getEdge(args.origin), net.getEdge(args.destination))
        if not edges:
            raise CrossroadsError(f"no route from {args.origin} to {args.destination}")
        route = [e.getID() for e in edges]
        routes = background_traffic(args.net, run_dir, args.traffic, seed=args.seed, duration_s=max(args.traffic, 1))
        sim = start_sumo(sumo_command(args.net, run_dir, seed=args.seed, routes=[routes]))
    except (CrossroadsError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        ego = EgoVehicle(sim, "ego", route, LaneCentreDriver(net, route))
        while ego.step():  # the ego first, then SUMO moves everyone
            sim.simulationStep()
            # ... the user's own TraCI calls go here ...
        t = sim.simulation.getTime()
    except KeyboardInterrupt:
        print("interrupted: outputs so far are kept", file=sys.stderr)
        return 130
    except CrossroadsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        close_sumo(sim)
    hits = [c.attrib for c in ET.parse(run_dir / COLLISION_FILE).getroot().iter("collision")]
    mine = [h for h in hits if "ego" in (h.get("collider"), h.get("victim"))]
    print(f"ego arrived at t={t:.2f} s via {' '.join(route)}; collisions involving it: {len(mine)}; outputs in {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Seeded background traffic from SUMO's own tools: randomTrips.py (shipped in eclipse-sumo) with
duarouter validation, written as a route file into the run directory."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import SimulationError

BACKGROUND_FILE = "background.rou.xml"


def sumo_tool(name: str) -> Path:
    """A script from SUMO's tools folder (the eclipse-sumo package's, else $SUMO_HOME's)."""
    homes = []
    try:
        import sumo

        homes.append(sumo.SUMO_HOME)
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        homes.append(os.environ["SUMO_HOME"])
    for home in homes:
        path = Path(home) / "tools" / name
        if path.is_file():
            return path
    raise SimulationError(f"SUMO tool {name} not found (install eclipse-sumo or set SUMO_HOME)")


def background_traffic(
    net: str | os.PathLike,
    run_dir: str | os.PathLike,
    vehicles: int,
    *,
    seed: int = 42,
    begin_s: float = 0.0,
    duration_s: float = 100.0,
    min_distance_m: float = 150.0,
    fringe_factor: float | str = "max",
    sumo_net=None,
) -> Path:
    """Write `vehicles` background trips departing evenly over [begin_s, begin_s + duration_s)
    (a density of vehicles / duration_s per second), routed by duarouter, into
    run_dir/background.rou.xml and return its path. Unroutable trips are dropped, so the file
    may hold a few fewer vehicles; each trip is at least min_distance_m long (straight line).

    fringe_factor (randomTrips --fringe-factor): "max", the default, makes every trip enter and
    leave at the network's fringe, so that no vehicle is inserted inside the map, where SUMO's
    insertion check does not see an ego straddling two lanes or leaving a junction; on a network
    without fringe edges (a closed grid) "max" means no preference. A number weights fringe edges
    that much more than inner ones (1: no preference). `sumo_net`: the already loaded sumolib Net
    of `net` (RoadNetwork.net), so that the fringe check does not read the file again."""
    if isinstance(vehicles, bool) or not isinstance(vehicles, int) or vehicles < 0:
        raise ValueError(f"the number of background vehicles must be an integer >= 0, got {vehicles!r}")
    if not (math.isfinite(duration_s) and duration_s > 0 and math.isfinite(begin_s) and begin_s >= 0):
        raise ValueError(f"need begin_s >= 0 and duration_s > 0, got {begin_s!r}, {duration_s!r}")
    run_dir = Path(run_dir)
    out = run_dir / BACKGROUND_FILE
    if vehicles == 0:
        out.write_text("<routes>\n</routes>\n")
        return out
    if fringe_factor == "max" and not _has_fringe(sumo_net if sumo_net is not None else net):
        fringe_factor = 1
    trips = run_dir / "background.trips.xml"
    tmp_out = run_dir / (BACKGROUND_FILE + ".part")
    cmd = [
        sys.executable, str(sumo_tool("randomTrips.py")),
        "--net-file", str(net),
        "--output-trip-file", str(trips),
        "--route-file", str(tmp_out),
        "--seed", str(int(seed)),
        "--begin", repr(float(begin_s)),
        "--end", repr(float(begin_s + duration_s)),
        "--period", repr(duration_s / vehicles),
        "--min-distance", repr(float(min_distance_m)),
        "--fringe-factor", str(fringe_factor),
        "--edge-permission", "passenger",
        "--prefix", "bg",
        "--trip-attributes", 'departLane="best" departSpeed="max"',
        "--validate",
        "--remove-loops",
    ]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SimulationError(f"randomTrips.py failed: {exc}") from None
    finally:
        for leftover in (trips, run_dir / "background.rou.alt.xml"):
            leftover.unlink(missing_ok=True)
    if proc.returncode != 0 or not tmp_out.is_file():
        tmp_out.unlink(missing_ok=True)
        lines = [ln for ln in (proc.stderr + proc.stdout).splitlines() if ln.strip()]
        raise SimulationError("randomTrips.py failed: " + (lines[-1] if lines else f"exit {proc.returncode}"))
    os.replace(tmp_out, out)
    return out


def _has_fringe(net) -> bool:
    """Whether some normal edge of the network (a sumolib Net or a file) that passenger cars may
    use has no incoming or no outgoing edge (randomTrips' fringe). Internal edges (a Net read
    with withInternal=True has them) never count: they always look like fringe edges."""
    if isinstance(net, (str, os.PathLike)):
        import sumolib

        net = sumolib.net.readNet(str(net))
    return any(edge.is_fringe() and edge.allows("passenger") for edge in net.getEdges(withInternal=False))


def read_background(routes_file: str | os.PathLike) -> list[tuple[str, float, tuple[str, ...]]]:
    """(vehicle id, depart time, route edges) of each vehicle of a route file."""
    result = []
    for veh in ET.parse(routes_file).getroot().iter("vehicle"):
        route = veh.find("route")
        edges = tuple(route.get("edges").split()) if route is not None else ()
        result.append((veh.get("id"), float(veh.get("depart")), edges))
    return result

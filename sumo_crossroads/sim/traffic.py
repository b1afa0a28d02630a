"""Seeded background traffic from SUMO's own tools: randomTrips.py (shipped in eclipse-sumo) with
duarouter validation, written as a route file into the run directory."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import SimulationError
from ..fileio import TEMP_PREFIX, check_output_target, write_atomic
from .sumo import _sumo_errors, comma_free_path, popen_whole

BACKGROUND_FILE = "background.rou.xml"
# At most this many background vehicles (randomTrips' output grows by about 8 MB/s without bound).
MAX_BACKGROUND_VEHICLES = 100_000
# Road length one vehicle occupies in a queue: SUMO's default vType (5 m long, 2.5 m gap).
VEHICLE_SPACE_M = 7.5
RANDOM_TRIPS_TIMEOUT_S = 600.0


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
    if vehicles > MAX_BACKGROUND_VEHICLES:
        raise ValueError(f"at most {MAX_BACKGROUND_VEHICLES:,} background vehicles, got {vehicles:,}")
    if not (math.isfinite(duration_s) and duration_s > 0 and math.isfinite(begin_s) and begin_s >= 0):
        raise ValueError(f"need begin_s >= 0 and duration_s > 0, got {begin_s!r}, {duration_s!r}")
    run_dir = Path(run_dir)
    out = check_output_target(run_dir / BACKGROUND_FILE)
    if vehicles == 0:
        write_atomic(out, "<routes>\n</routes>\n")
        return out
    loaded = sumo_net if sumo_net is not None else _read_net(net)
    capacity = network_capacity(loaded)
    if vehicles > capacity:
        raise ValueError(f"{vehicles:,} background vehicles do not fit on {net}: its lanes hold about "
                         f"{capacity:,} vehicles ({VEHICLE_SPACE_M:g} m each)")
    if fringe_factor == "max" and not _has_fringe(loaded):
        fringe_factor = 1
    # randomTrips and duarouter write into a private folder (relative names: no comma reaches
    # their list-valued options), which is removed whatever happens.
    try:
        work = tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}traffic-", dir=run_dir)
    except OSError as exc:
        raise SimulationError(f"cannot write into {run_dir}: {exc.strerror or exc}") from None
    cmd = [
        sys.executable, str(sumo_tool("randomTrips.py")),
        "--net-file", comma_free_path(os.path.abspath(net)),
        "--output-trip-file", "trips.xml",
        "--route-file", "routes.rou.xml",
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
        returncode, text = _run_tool(cmd, work)
        routes = Path(work) / "routes.rou.xml"
        if returncode != 0 or not routes.is_file():
            raise SimulationError("randomTrips.py failed: " + (_tool_errors(text) or f"exit status {returncode}"))
        check_output_target(out)
        try:
            os.replace(routes, out)
        except OSError as exc:
            raise SimulationError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def _run_tool(cmd: list[str], cwd: str) -> tuple[int, str]:
    """Run a SUMO tool in its own process group (a Ctrl-C to the terminal does not reach it, and
    it and its children, e.g. duarouter, are killed on any exception, a KeyboardInterrupt or a
    timeout included); return its exit status and its stderr + stdout."""
    log = os.path.join(cwd, "tool.log")
    with open(log, "wb") as fh:
        proc = popen_whole(cmd, cwd=cwd, stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT)
    try:
        returncode = proc.wait(RANDOM_TRIPS_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise SimulationError(f"randomTrips.py took longer than {RANDOM_TRIPS_TIMEOUT_S:g} s") from None
    finally:
        try:  # the whole group: the tool's children (duarouter) outlive a killed randomTrips
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:  # the group has ended
            pass
        proc.wait()
    with open(log, errors="replace") as fh:
        return returncode, fh.read()


def _tool_errors(text: str) -> str:
    """The tool's error, whole, on one line: SUMO's `Error:` lines with what follows them, else
    the last line of a Python traceback, else all it printed."""
    if "Error:" in text:
        return _sumo_errors(text)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if "Traceback (most recent call last):" in lines:
        return lines[-1]
    return " ".join(lines)


def _read_net(net):
    import sumolib

    try:
        return sumolib.net.readNet(str(net))
    except Exception as exc:  # noqa: BLE001 - sumolib raises whatever expat or its parser raise
        raise SimulationError(f"cannot read the network {net}: {exc}") from None


def network_capacity(net) -> int:
    """About how many vehicles the network's lanes hold bumper to bumper (a sumolib Net)."""
    length = sum(lane.getLength() for edge in net.getEdges() if not edge.getID().startswith(":")
                 for lane in edge.getLanes())
    return int(length // VEHICLE_SPACE_M)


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

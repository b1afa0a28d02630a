"""Background traffic on the Fig. 1 map under each junction type: why the map uses actuated lights.

Random fringe-to-fringe trips (SUMO's randomTrips.py, seed 1) for 1800 s, simulated until 2400 s.

    /work/venv/bin/python tools/junction_types.py           # periods 0.7 s and 0.5 s
    /work/venv/bin/python tools/junction_types.py --quick   # period 0.5 s only
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import sumolib

from sumo_crossroads.network import build_network, fig1_spec

VARIANTS = {
    "traffic_light/actuated": dict(junction_type="traffic_light", tls_type="actuated"),
    "traffic_light/static": dict(junction_type="traffic_light", tls_type="static"),
    "priority": dict(junction_type="priority"),
    "right_before_left": dict(junction_type="right_before_left"),
}


def _simulate(net: Path, period: float, work: Path) -> dict:
    tools = Path(os.environ.get("SUMO_HOME", Path(sumolib.__file__).parents[1] / "sumo")) / "tools"
    routes, summary, stats = work / "trips.rou.xml", work / "summary.xml", work / "stats.xml"
    subprocess.run(
        [sys.executable, str(tools / "randomTrips.py"), "-n", str(net), "-o", str(work / "trips.xml"),
         "-r", str(routes), "-p", str(period), "-e", "1800", "--seed", "1", "--fringe-factor", "10"],
        check=True, capture_output=True,
    )
    subprocess.run(
        [sumolib.checkBinary("sumo"), "-n", str(net), "-r", str(routes), "-e", "2400", "--seed", "1",
         "--no-step-log", "--no-warnings", "--duration-log.statistics", "--summary-output", str(summary), "--statistic-output", str(stats)],
        check=True, capture_output=True,
    )
    running = [int(s.get("running")) for s in ET.parse(summary).getroot()]
    root = ET.parse(stats).getroot()
    trips = root.find("vehicleTripStatistics")
    return {
        "running_median": statistics.median(running[600:1800]),
        "inserted": int(root.find("vehicles").get("inserted")),
        "loaded": int(root.find("vehicles").get("loaded")),
        "teleports": int(root.find("teleports").get("total")),
        "collisions": int(root.find("safety").get("collisions")),
        "mean_speed_mps": round(float(trips.get("speed")), 2),
        "mean_waiting_s": round(float(trips.get("waitingTime")), 1),
    }


def run(quick: bool) -> dict:
    periods = (0.5,) if quick else (0.7, 0.5)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, kwargs in VARIANTS.items():
            spec = dataclasses.replace(fig1_spec(), name="fig1_" + name.replace("/", "_"), **kwargs)
            net = build_network(spec, tmp)
            for period in periods:
                results[f"{name} period={period}s"] = _simulate(net, period, Path(tmp))
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the 0.5 s period")
    print(json.dumps(run(parser.parse_args().quick), indent=2))

"""Small SUMO networks for the tests, built by netconvert from plain node and edge XML."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import sumolib

from sumo_crossroads.network import load_network


def plain_network(tmp_path, name: str, nodes: str, edges: str, *options: str, connections: str | None = None):
    """netconvert of the plain XML `nodes`, `edges` (and `connections`) written into tmp_path,
    with netconvert `options`, as <name>.net.xml there; returns it loaded as a RoadNetwork."""
    d = Path(tmp_path)
    (d / f"{name}.nod.xml").write_text(nodes)
    (d / f"{name}.edg.xml").write_text(edges)
    args = [sumolib.checkBinary("netconvert"), "-n", f"{name}.nod.xml", "-e", f"{name}.edg.xml"]
    if connections is not None:
        (d / f"{name}.con.xml").write_text(connections)
        args += ["-x", f"{name}.con.xml"]
    subprocess.run([*args, *options, "-o", f"{name}.net.xml"], cwd=d, check=True, capture_output=True, timeout=60)
    return load_network(d / f"{name}.net.xml")


def street_with_turnaround(tmp_path, name: str, junction_type: str):
    """A street W - J0 - E of one-lane roads each way (`inw`, `outw`; `in`, `out`), J0 of
    `junction_type`, with SUMO's turnaround connection from `out` onto `in` at J0."""
    nodes = (f'<nodes><node id="W" x="-400" y="0"/><node id="J0" x="0" y="0" type="{junction_type}"/>'
             '<node id="E" x="150" y="0"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
                    for e, a, b in (("inw", "W", "J0"), ("outw", "J0", "W"), ("in", "J0", "E"), ("out", "E", "J0")))
    return plain_network(tmp_path, name, nodes, f"<edges>{edges}</edges>",
                         connections='<connections><connection from="out" to="in" fromLane="0" toLane="0"/></connections>')


def drive_with_stream(sim, ego, route_id: str, every_s: float, stream_until_s: float, until_s: float,
                      on_step=None) -> int:
    """Step SUMO and the ego until `until_s` or its arrival, adding a vehicle on route `route_id`
    at its maximum speed every `every_s` s before `stream_until_s`; `on_step(t)` after each
    step. Returns how many were added."""
    k, every = 0, round(every_s * 20)
    while sim.simulation.getTime() < until_s:
        t = sim.simulation.getTime()
        if t < stream_until_s and round(t * 20) % every == 0:
            sim.vehicle.add(f"{route_id}{k}", route_id, depart="now", departSpeed="max")
            k += 1
        sim.simulationStep()
        if not ego.step():
            break
        if on_step is not None:
            on_step(t)
    return k


def _body(sim, veh_id: str) -> np.ndarray:
    """The corners (4 x 2) of vehicle `veh_id`'s body in SUMO: its front bumper's centre, its
    heading (SUMO's angle: degrees clockwise from north), its vType's length and width."""
    x, y = sim.vehicle.getPosition(veh_id)
    h = math.radians(90.0 - sim.vehicle.getAngle(veh_id))
    d = np.array([math.cos(h), math.sin(h)])
    n = 0.5 * sim.vehicle.getWidth(veh_id) * np.array([-d[1], d[0]])
    front = np.array([x, y])
    back = front - sim.vehicle.getLength(veh_id) * d
    return np.array([front + n, front - n, back - n, back + n])


def body_gap_m(sim, a: str, b: str) -> float:
    """The separating-axis gap [m] between the bodies of vehicles a and b (rectangles): > 0 apart
    (a lower bound of their distance), <= 0 overlapping. SUMO's collision check does not see every
    overlap (none between the internal lanes of an unregulated junction, which are not foes)."""
    pa, pb = _body(sim, a), _body(sim, b)
    best = -math.inf
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        axes = np.column_stack([-edges[:, 1], edges[:, 0]]) / np.hypot(edges[:, 0], edges[:, 1])[:, None]
        ja, jb = pa @ axes.T, pb @ axes.T
        best = max(best, float(np.max(np.maximum(jb.min(axis=0) - ja.max(axis=0), ja.min(axis=0) - jb.max(axis=0)))))
    return best

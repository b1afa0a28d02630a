"""Small SUMO networks for the tests, built by netconvert from plain node and edge XML."""

from __future__ import annotations

import subprocess
from pathlib import Path

import sumolib

from sumo_crossroads.network import load_network
from sumo_crossroads.sim.contact import body_corners, separation_m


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


def street_with_turnaround(tmp_path, name: str, junction_type: str, east_m: float = 150.0, through: bool = False):
    """A street W - J0 - E of one-lane roads each way (`inw`, `outw`; `in`, `out`; W 400 m west,
    E `east_m` east of J0), J0 of `junction_type`, with SUMO's turnaround connection from `out`
    onto `in` at J0 (and, with `through`, the straight one from `out` onto `outw`)."""
    nodes = (f'<nodes><node id="W" x="-400" y="0"/><node id="J0" x="0" y="0" type="{junction_type}"/>'
             f'<node id="E" x="{east_m}" y="0"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
                    for e, a, b in (("inw", "W", "J0"), ("outw", "J0", "W"), ("in", "J0", "E"), ("out", "E", "J0")))
    straight = '<connection from="out" to="outw" fromLane="0" toLane="0"/>' if through else ""
    return plain_network(tmp_path, name, nodes, f"<edges>{edges}</edges>",
                         connections=f'<connections><connection from="out" to="in" fromLane="0" toLane="0"/>{straight}</connections>')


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



def body_gap_m(sim, a: str, b: str) -> float:
    """The separating-axis gap [m] between the bodies of vehicles a and b in SUMO (rectangles from
    their front bumpers, angles, vType lengths and widths): > 0 apart, <= 0 overlapping."""
    def body(v):
        x, y = sim.vehicle.getPosition(v)
        return body_corners(x, y, sim.vehicle.getAngle(v), sim.vehicle.getLength(v), sim.vehicle.getWidth(v))
    return separation_m(body(a), body(b))


def unregulated_crossroads(tmp_path, radius_m: float | None = None):
    """A crossroads J of one-lane roads, unregulated (SUMO arbitrates nothing there): `a` from the
    west onto `b` to the east, `n` from the north onto `s` to the south; J's radius `radius_m`
    (netconvert's default without)."""
    radius = f' radius="{radius_m}"' if radius_m is not None else ""
    nodes = ('<nodes><node id="W" x="-300" y="0"/><node id="E" x="300" y="0"/><node id="N" x="0" y="300"/>'
             f'<node id="S" x="0" y="-300"/><node id="J" x="0" y="0" type="unregulated"{radius}/></nodes>')
    edges = ('<edges><edge id="a" from="W" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="b" from="J" to="E" numLanes="1" speed="13.89"/>'
             '<edge id="n" from="N" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="s" from="J" to="S" numLanes="1" speed="13.89"/></edges>')
    return plain_network(tmp_path, "cross", nodes, edges, "--no-turnarounds")


def wide_crossroads(tmp_path, radius_m: float, lanes: int, *options: str, junction_type: str = "priority"):
    """A crossroads C (`junction_type`, priority by default) of radius `radius_m` with arms W, E
    (the main road) and N, S, 150 m each, `lanes` lanes each way (roads WC, CW, ...), built with
    netconvert `options`."""
    arms = {"W": (-150, 0), "E": (150, 0), "N": (0, 150), "S": (0, -150)}
    nodes = (f'<nodes><node id="C" x="0" y="0" type="{junction_type}" radius="{radius_m}"/>'
             + "".join(f'<node id="{n}" x="{x}" y="{y}"/>' for n, (x, y) in arms.items()) + "</nodes>")
    edges = "<edges>" + "".join(
        f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="{lanes}" speed="13.89" priority="{2 if n in "WE" else 1}"/>'
        for n in arms for a, b in ((n, "C"), ("C", n))) + "</edges>"
    return plain_network(tmp_path, "wide", nodes, edges, "--no-turnarounds", *options)

"""Small SUMO networks for the tests, built by netconvert from plain node and edge XML."""

from __future__ import annotations

import subprocess
from pathlib import Path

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

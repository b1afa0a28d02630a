"""Small plain-XML networks built with netconvert for the SUMO bridge tests (sumo_crossroads.sim)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import sumolib

# Arms of one crossroads: name -> (x, y) of the outer node; the centre node C is at (0, 0).
_ARMS = {"W": (-1.0, 0.0), "E": (1.0, 0.0), "S": (0.0, -1.0), "N": (0.0, 1.0)}


def build_crossroads(out_dir: Path, *, tls: bool = False, lanes: int = 1, arm_m: float = 100.0) -> Path:
    """One four-arm crossroads, one road (one-way edge) per direction: `WC` from W to C, `CE` from C
    to E, and so on. W-E is the priority road (priority 2, N-S 1) unless `tls` makes C signalised."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = out_dir / f"cross_{'tls' if tls else 'prio'}_{lanes}"
    ctype = "traffic_light" if tls else "priority"
    nodes = [f'<node id="C" x="0" y="0" type="{ctype}"/>']
    nodes += [f'<node id="{n}" x="{ux * arm_m}" y="{uy * arm_m}" type="dead_end"/>' for n, (ux, uy) in _ARMS.items()]
    edges = []
    for n in _ARMS:
        prio = 2 if n in "WE" else 1
        for a, b in ((n, "C"), ("C", n)):
            edges.append(
                f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="{lanes}" width="3.0" speed="13.89" priority="{prio}"/>'
            )
    Path(f"{stem}.nod.xml").write_text("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    Path(f"{stem}.edg.xml").write_text("<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    net = Path(f"{stem}.net.xml")
    subprocess.run(
        [
            sumolib.checkBinary("netconvert"),
            "--node-files", f"{stem}.nod.xml", "--edge-files", f"{stem}.edg.xml",
            "--output-file", str(net), "--no-turnarounds", "--offset.disable-normalization",
            "--default.junctions.radius", "6", "--no-warnings",
        ],
        check=True, capture_output=True,
    )
    return net


def test_crossroads_has_the_eight_roads_and_real_junction(tmp_path):
    for tls in (False, True):
        net = sumolib.net.readNet(str(build_crossroads(tmp_path, tls=tls)), withInternal=True)
        names = {e.getID() for e in net.getEdges(withInternal=False)}
        assert names == {f"{a}C" for a in _ARMS} | {f"C{a}" for a in _ARMS}
        assert net.getNode("C").getType() == ("traffic_light" if tls else "priority")
        assert {e.getID() for e in net.getEdge("WC").getOutgoing()} == {"CE", "CN", "CS"}

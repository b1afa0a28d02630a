"""Small plain-XML networks built with netconvert for the SUMO bridge tests (sumo_crossroads.sim)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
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


class PolylinePath:
    """A test path through lane centre lines (corners in heading; enough to place an ego): the
    `length` / `evaluate(s) -> (x, y, theta, kappa)` interface of geometry.Path."""

    def __init__(self, points):
        p = np.asarray(points, dtype=float)
        keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-6]
        self.p = p[keep]
        seg = np.diff(self.p, axis=0)
        self.s = np.r_[0.0, np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))]
        self.heading = np.arctan2(seg[:, 1], seg[:, 0])
        self.length = float(self.s[-1])

    def evaluate(self, s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.heading) - 1)
        u = s - self.s[i]
        th = self.heading[i]
        return self.p[i, 0] + u * np.cos(th), self.p[i, 1] + u * np.sin(th), th, np.zeros_like(s)


def lane_path(net_file, edges, lane_index: int = 0, start_m: float = 0.0, end_m: float | None = None) -> PolylinePath:
    """The centre line of lane `lane_index` along `edges` with the junctions' internal lanes,
    from start_m (on the first edge) to end_m (on the last edge, default its end)."""
    net = sumolib.net.readNet(str(net_file), withInternal=True)
    lanes = []
    for a, b in zip(edges, edges[1:]):
        conns = [c for c in net.getEdge(a).getConnections(net.getEdge(b)) if c.getFromLane().getIndex() == lane_index]
        conn = conns[0] if conns else net.getEdge(a).getConnections(net.getEdge(b))[0]
        lanes.append(conn.getFromLane())
        via = conn.getViaLaneID()
        while via:
            lane = net.getLane(via)
            lanes.append(lane)
            nxt = [c.getViaLaneID() for c in lane.getOutgoing() if c.getViaLaneID()]
            via = nxt[0] if nxt and nxt[0].startswith(":") else ""
    lanes.append(conn.getToLane() if len(edges) > 1 else net.getEdge(edges[0]).getLane(lane_index))
    pts, changes, prev = [], [], None
    for lane in lanes:
        shape = list(lane.getShape())
        if pts and math.dist(pts[-1], shape[0]) > 0.5:  # change to another lane within 15 m
            side = 1 if lane.getIndex() > prev.getIndex() else -1
            changes.append((float(PolylinePath(pts).length), side))
            offsets = np.r_[0.0, np.cumsum(np.hypot(*np.diff(np.array(shape), axis=0).T))]
            shape = [sumolib.geomhelper.positionAtShapeOffset(shape, 15.0)] + [
                p for p, o in zip(shape, offsets) if o > 15.0
            ]
        pts += shape
        prev = lane
    full = PolylinePath(pts)
    first_len = lanes[0].getLength()
    last_len = lanes[-1].getLength()
    s0 = start_m
    s1 = full.length - last_len + (last_len if end_m is None else end_m)
    s = np.r_[s0, full.s[(full.s > s0) & (full.s < s1)], s1]
    x, y, _, _ = full.evaluate(s)
    assert first_len > start_m
    path = PolylinePath(np.c_[x, y])
    path.lane_changes = tuple((c - s0, c - s0 + 15.0, side) for c, side in changes)
    return path

"""Plain-XML networks of straight one-way roads meeting at four-way crossroads, built with netconvert.

A `NetworkSpec` (nodes, roads) is written as `<name>.nod.xml`, `<name>.edg.xml`, `<name>.con.xml`
and `<name>.netccfg`; netconvert turns them into `<name>.net.xml`. Lane connections follow the
paper's rule: right turns from the rightmost lane to the rightmost lane, left turns from the
leftmost lane to the leftmost lane, straight on lane to same lane.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..errors import NetworkError

JUNCTION_TYPES = ("traffic_light", "priority", "right_before_left", "allway_stop")
TLS_TYPES = ("actuated", "static")

# The turn planner starts a 90 degree turn 7.07 m before the corner of the two lane centre lines
# (xc = 5 m), i.e. 8.57 m from the junction centre; this radius makes SUMO's junction end there too.
DEFAULT_JUNCTION_RADIUS_M = 5.5


@dataclass(frozen=True)
class NodeSpec:
    id: str
    x: float
    y: float
    junction: bool  # a crossroads (True) or a dead end at the map's fringe (False)


@dataclass(frozen=True)
class RoadSpec:
    name: str
    from_node: str
    to_node: str
    num_lanes: int


@dataclass(frozen=True)
class NetworkSpec:
    name: str
    nodes: tuple[NodeSpec, ...]
    roads: tuple[RoadSpec, ...]
    lane_width: float = 3.0
    speed_mps: float = 13.89
    junction_type: str = "traffic_light"
    tls_type: str = "actuated"  # traffic-light programs: gap-actuated phases, or SUMO's fixed 90 s cycle
    junction_radius: float = DEFAULT_JUNCTION_RADIUS_M
    # all-red clearance after each yellow: a slow vehicle (the ego turns at 3 m/s, about 5.5 s from
    # the stop line until its tail leaves the junction) clears before the crossing road gets green
    tls_allred_s: int = 3

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", self.name):
            raise ValueError(f"network name {self.name!r}: use letters, digits, '_', '-', '.'")
        if self.junction_type not in JUNCTION_TYPES:
            raise ValueError(f"junction type {self.junction_type!r}: one of {', '.join(JUNCTION_TYPES)}")
        if self.tls_type not in TLS_TYPES:
            raise ValueError(f"traffic light type {self.tls_type!r}: one of {', '.join(TLS_TYPES)}")
        if not self.lane_width > 0:
            raise ValueError(f"lane width must be > 0 m, got {self.lane_width}")
        if not self.speed_mps > 0:
            raise ValueError(f"speed must be > 0 m/s, got {self.speed_mps}")
        if isinstance(self.tls_allred_s, bool) or not isinstance(self.tls_allred_s, int) or self.tls_allred_s < 0:
            raise ValueError(f"all-red time must be a whole number of seconds >= 0, got {self.tls_allred_s!r}")
        if not self.junction_radius >= 0:
            raise ValueError(f"junction radius must be >= 0 m, got {self.junction_radius}")
        ids = {n.id for n in self.nodes}
        for r in self.roads:
            if r.num_lanes < 1:
                raise ValueError(f"road {r.name}: num_lanes must be >= 1")
            if r.from_node not in ids or r.to_node not in ids:
                raise ValueError(f"road {r.name}: unknown node")
        if len({r.name for r in self.roads}) != len(self.roads):
            raise ValueError("road names must be unique")


@dataclass(frozen=True)
class LaneConnection:
    from_road: str
    to_road: str
    from_lane: int  # SUMO lane index, 0 = rightmost
    to_lane: int
    direction: str  # s, l, r


def grid_spec(
    rows: int,
    cols: int,
    length: float = 100.0,
    lanes: int = 2,
    lane_width: float = 3.0,
    origin: tuple[float, float] = (0.0, 0.0),
    junction_type: str = "traffic_light",
    tls_type: str = "actuated",
    junction_radius: float = DEFAULT_JUNCTION_RADIUS_M,
    name: str | None = None,
) -> NetworkSpec:
    """A Manhattan grid of `rows` x `cols` four-way crossroads `length` m apart, one-way roads.

    Columns (x = origin_x + c * length) alternate north, south, north, ...; rows
    (y = origin_y + r * length) alternate east, west, east, .... Every street continues one road
    past the outer crossroads to a dead end, so every crossroads has four roads. Roads are named
    r1..rN: the columns west to east, each in driving order, then the rows south to north.
    """
    if rows < 1 or cols < 1:
        raise ValueError(f"grid needs rows, cols >= 1, got {rows} x {cols}")
    if not length > 0:
        raise ValueError(f"road length must be > 0 m, got {length}")
    if lanes < 1:
        raise ValueError(f"lanes must be >= 1, got {lanes}")
    x0, y0 = origin

    def node_id(r: int, c: int) -> str:
        return f"n{r}_{c}"

    nodes = []
    for r in range(-1, rows + 1):
        for c in range(-1, cols + 1):
            inside_r, inside_c = 0 <= r < rows, 0 <= c < cols
            if inside_r or inside_c:
                nodes.append(NodeSpec(node_id(r, c), x0 + c * length, y0 + r * length, inside_r and inside_c))
    roads = []

    def add_street(cells: list[tuple[int, int]]) -> None:
        for a, b in zip(cells, cells[1:]):
            roads.append(RoadSpec(f"r{len(roads) + 1}", node_id(*a), node_id(*b), lanes))

    for c in range(cols):
        cells = [(r, c) for r in range(-1, rows + 1)]
        add_street(cells if c % 2 == 0 else cells[::-1])
    for r in range(rows):
        cells = [(r, c) for c in range(-1, cols + 1)]
        add_street(cells if r % 2 == 0 else cells[::-1])
    return NetworkSpec(
        name=name or f"grid{rows}x{cols}",
        nodes=tuple(nodes),
        roads=tuple(roads),
        lane_width=lane_width,
        junction_type=junction_type,
        tls_type=tls_type,
        junction_radius=junction_radius,
    )


def _heading(spec_nodes: dict[str, NodeSpec], road: RoadSpec) -> float:
    a, b = spec_nodes[road.from_node], spec_nodes[road.to_node]
    return math.atan2(b.y - a.y, b.x - a.x)


def turn_direction(heading_in: float, heading_out: float) -> str:
    """s, l, r or t (turnaround) from the change of heading at a crossroads."""
    d = math.remainder(heading_out - heading_in, 2 * math.pi)
    if abs(d) < math.pi / 4:
        return "s"
    if abs(d) > 3 * math.pi / 4:
        return "t"
    return "l" if d > 0 else "r"


def lane_connections(spec: NetworkSpec) -> list[LaneConnection]:
    """The paper's lane rule at every crossroads; no turnarounds."""
    nodes = {n.id: n for n in spec.nodes}
    outgoing: dict[str, list[RoadSpec]] = {}
    for road in spec.roads:
        outgoing.setdefault(road.from_node, []).append(road)
    result = []
    for a in spec.roads:
        for b in outgoing.get(a.to_node, []):
            direction = turn_direction(_heading(nodes, a), _heading(nodes, b))
            n_in, n_out = a.num_lanes, b.num_lanes
            if direction == "t":
                continue
            if direction == "r":
                pairs = [(0, 0)]
            elif direction == "l":
                pairs = [(n_in - 1, n_out - 1)]
            else:  # lane to same lane; a narrowing merges, a widening fans out from the leftmost
                pairs = [(i, min(i, n_out - 1)) for i in range(n_in)]
                pairs += [(n_in - 1, k) for k in range(n_in, n_out)]
            result += [LaneConnection(a.name, b.name, i, k, direction) for i, k in pairs]
    return result


def _fmt(v: float) -> str:
    return f"{v:.2f}"


def plain_xml(spec: NetworkSpec) -> dict[str, str]:
    """File name -> text of the plain-XML sources and the netconvert configuration."""
    n = spec.name
    nod = ['<?xml version="1.0" encoding="UTF-8"?>', "<nodes>"]
    for node in spec.nodes:
        kind = f' type="{spec.junction_type}"' if node.junction else ""
        nod.append(f'    <node id="{node.id}" x="{_fmt(node.x)}" y="{_fmt(node.y)}"{kind}/>')
    nod.append("</nodes>")
    edg = ['<?xml version="1.0" encoding="UTF-8"?>', "<edges>"]
    for r in spec.roads:
        edg.append(
            f'    <edge id="{r.name}" from="{r.from_node}" to="{r.to_node}" numLanes="{r.num_lanes}"'
            f' width="{_fmt(spec.lane_width)}" speed="{_fmt(spec.speed_mps)}" spreadType="center"/>'
        )
    edg.append("</edges>")
    con = ['<?xml version="1.0" encoding="UTF-8"?>', "<connections>"]
    for c in lane_connections(spec):
        con.append(
            f'    <connection from="{c.from_road}" to="{c.to_road}" fromLane="{c.from_lane}" toLane="{c.to_lane}"/>'
        )
    con.append("</connections>")
    cfg = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<configuration>",
        "    <input>",
        f"        <node-files value={quoteattr(n + '.nod.xml')}/>",
        f"        <edge-files value={quoteattr(n + '.edg.xml')}/>",
        f"        <connection-files value={quoteattr(n + '.con.xml')}/>",
        "    </input>",
        "    <output>",
        f"        <output-file value={quoteattr(n + '.net.xml')}/>",
        "    </output>",
        "    <processing>",
        '        <offset.disable-normalization value="true"/>',
        '        <no-turnarounds value="true"/>',
        "    </processing>",
        "    <junctions>",
        f'        <default.junctions.radius value="{_fmt(spec.junction_radius)}"/>',
        "    </junctions>",
        "    <tls_building>",
        f'        <tls.default-type value="{spec.tls_type}"/>',
        '        <tls.yellow.time value="3"/>',  # netconvert adds all-red phases only with an explicit yellow time
        f'        <tls.allred.time value="{spec.tls_allred_s}"/>',
        "    </tls_building>",
        "</configuration>",
    ]
    files = {
        f"{n}.nod.xml": nod,
        f"{n}.edg.xml": edg,
        f"{n}.con.xml": con,
        f"{n}.netccfg": cfg,
    }
    return {name: "\n".join(lines) + "\n" for name, lines in files.items()}


_HEADER = re.compile(r"<!-- generated on .*?-->\n", re.S)


@lru_cache(maxsize=1)
def netconvert_version() -> str:
    """The version of the netconvert that `sumolib.checkBinary` finds, e.g. '1.28.0'."""
    out = _run_netconvert(["--version"], cwd=None)
    m = re.search(r"netconvert\s+(?:Version\s+)?v?(\S+)", out)
    return m.group(1) if m else "unknown"


def _run_netconvert(args: list[str], cwd: Path | None) -> str:
    import sumolib

    binary = sumolib.checkBinary("netconvert")
    try:
        proc = subprocess.run([binary, *args], cwd=cwd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetworkError(f"cannot run netconvert ({binary}): {exc}") from exc
    # netconvert ignores a configuration option it cannot parse with "Error: ..." and exit status 0
    errors = [ln.strip() for ln in (proc.stderr + proc.stdout).splitlines() if ln.startswith("Error:")]
    if proc.returncode != 0 or errors:
        msg = " ".join(errors) or " ".join((proc.stderr or proc.stdout).split()) or f"exit status {proc.returncode}"
        raise NetworkError(f"netconvert failed: {msg}")
    return proc.stdout


def _pin_header(net_xml: str, spec_name: str, version: str) -> str:
    """Replace netconvert's header (date, absolute paths) by a fixed one, for byte-identical rebuilds."""
    pinned = (
        f"<!-- generated by sumo-crossroads with netconvert {version} from {spec_name}.netccfg"
        f" (netconvert -c {spec_name}.netccfg) -->\n"
    )
    text, count = _HEADER.subn(pinned, net_xml, count=1)
    if count != 1:
        raise NetworkError("netconvert output has no header comment to pin")
    return text


def build_network(spec: NetworkSpec, out_dir: str | os.PathLike) -> Path:
    """Write the sources of `spec` and build `<out_dir>/<name>.net.xml`; returns that path.

    Everything is built in a temporary directory beside `out_dir` and moved in only when
    netconvert succeeded, so a failure leaves `out_dir` as it was. Raises NetworkError.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NetworkError(f"cannot create output directory {out}: {exc}") from exc
    files = plain_xml(spec)
    net_name = f"{spec.name}.net.xml"
    tmp = Path(tempfile.mkdtemp(prefix=f".{spec.name}-", dir=out))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")
        _run_netconvert(["-c", f"{spec.name}.netccfg"], cwd=tmp)
        net_path = tmp / net_name
        text = net_path.read_text(encoding="utf-8")
        net_path.write_text(_pin_header(text, spec.name, netconvert_version()), encoding="utf-8")
        for name in [*files, net_name]:
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / net_name


def build_spider(out_dir: str | os.PathLike, arms: int, circles: int, radius_m: float = 80.0,
                 lanes: int = 2, turnarounds: bool = False) -> Path:
    """A `netgenerate --spider` network (junction angles of 360/arms degrees, two-way roads;
    turnarounds only if `turnarounds`) as out_dir/spider<arms>x<circles>[t].net.xml; returns its
    path. Raises NetworkError."""
    if not (arms >= 3 and circles >= 1 and radius_m > 0 and lanes >= 1):
        raise ValueError(f"spider needs arms >= 3, circles >= 1, radius > 0, lanes >= 1; got "
                         f"{arms}, {circles}, {radius_m}, {lanes}")
    out = Path(out_dir) / f"spider{arms}x{circles}{'t' if turnarounds else ''}.net.xml"
    return _netgenerate(out, ["--spider", f"--spider.arm-number={arms}", f"--spider.circle-number={circles}",
                              f"--spider.space-radius={radius_m}", f"--default.lanenumber={lanes}"]
                        + ([] if turnarounds else ["--no-turnarounds"]))


def build_random(out_dir: str | os.PathLike, seed: int, iterations: int = 60, lanes: int = 1) -> Path:
    """A seeded `netgenerate --rand` network (random junction angles and road lengths, two-way
    roads, SUMO's turnarounds) as out_dir/rand<seed>.net.xml; returns its path."""
    if not (isinstance(seed, int) and iterations >= 1 and lanes >= 1):
        raise ValueError(f"random network needs an integer seed, iterations >= 1, lanes >= 1; got {seed!r}, "
                         f"{iterations}, {lanes}")
    return _netgenerate(Path(out_dir) / f"rand{seed}.net.xml",
                        ["--rand", f"--seed={seed}", f"--rand.iterations={iterations}", f"--default.lanenumber={lanes}"])


def build_netgenerate_grid(out_dir: str | os.PathLike, number: int = 4, length_m: float = 100.0,
                           lanes: int = 3) -> Path:
    """A `netgenerate --grid` network of two-way roads with `lanes` lanes (SUMO's turnarounds) as
    out_dir/ngrid<number>x<lanes>.net.xml; returns its path."""
    if not (number >= 2 and length_m > 0 and lanes >= 1):
        raise ValueError(f"grid needs number >= 2, length > 0, lanes >= 1; got {number}, {length_m}, {lanes}")
    return _netgenerate(Path(out_dir) / f"ngrid{number}x{lanes}.net.xml",
                        ["--grid", f"--grid.number={number}", f"--grid.length={length_m}", f"--default.lanenumber={lanes}"])


def _netgenerate(out: Path, args: list[str]) -> Path:
    import sumolib

    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sumolib.checkBinary("netgenerate"), *args, "-o", str(out)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetworkError(f"cannot run netgenerate: {exc}") from exc
    if proc.returncode != 0:
        raise NetworkError("netgenerate failed: " + " ".join((proc.stderr or proc.stdout).split()))
    return out


def sumo_example_networks() -> Path:
    """The folder of example networks shipped in the eclipse-sumo package (tools/game/*/)."""
    import sumo

    return Path(os.path.dirname(sumo.__file__)) / "tools" / "game"


def build_dead_end(out_dir: str | os.PathLike, lanes: int = 1, length_m: float = 100.0,
                   lane_width_m: float = 3.2) -> Path:
    """A two-way street from a junction J0 (where a side road `side` leaves) to a dead end J1:
    roads `in` (J0 -> J1) and `out` (J1 -> J0) with `lanes` lanes each; netconvert's turnaround at
    the dead end is the only way from `in` to `out`. Written as out_dir/dead_end<lanes>.net.xml;
    returns its path. Raises NetworkError."""
    if not (isinstance(lanes, int) and lanes >= 1 and length_m > 0 and lane_width_m > 0):
        raise ValueError(f"dead end needs lanes >= 1, length > 0, lane width > 0; got {lanes}, {length_m}, {lane_width_m}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = f"dead_end{lanes}"
    nodes = (f'<nodes>\n  <node id="S" x="{_fmt(-length_m)}" y="0"/>\n  <node id="J0" x="0" y="0" type="priority"/>\n'
             f'  <node id="J1" x="{_fmt(length_m)}" y="0" type="dead_end"/>\n</nodes>\n')
    edges = ("<edges>\n"
             f'  <edge id="side" from="S" to="J0" numLanes="{lanes}" speed="13.89" width="{_fmt(lane_width_m)}"/>\n'
             f'  <edge id="in" from="J0" to="J1" numLanes="{lanes}" speed="13.89" width="{_fmt(lane_width_m)}"/>\n'
             f'  <edge id="out" from="J1" to="J0" numLanes="{lanes}" speed="13.89" width="{_fmt(lane_width_m)}"/>\n'
             "</edges>\n")
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        (Path(tmp) / f"{name}.nod.xml").write_text(nodes, encoding="utf-8")
        (Path(tmp) / f"{name}.edg.xml").write_text(edges, encoding="utf-8")
        _run_netconvert([f"--node-files={name}.nod.xml", f"--edge-files={name}.edg.xml",
                         "--offset.disable-normalization", "-o", f"{name}.net.xml"], cwd=Path(tmp))
        os.replace(Path(tmp) / f"{name}.net.xml", out / f"{name}.net.xml")
    return out / f"{name}.net.xml"

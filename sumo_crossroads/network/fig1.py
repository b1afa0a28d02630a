"""The paper's Fig. 1 map, reconstructed (the figure is not in the text; see networks/fig1/README.md).

A 4 x 4 Manhattan grid of one-way roads, crossroads at x in {-100, 0, 100, 200} m and
y in {100, 200, 300, 400} m, every street continuing one road to a dead end. Two lanes of 3 m on
every road except r22 (one lane). Names are chosen so that the paper's routes exist and need
left turns, right turns and lane changes: r1->r6, r17->r13, r16->r14, r10->r20 (Figs. 8-9) and
r11->r15 (Figs. 11-14).
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from .. import __version__
from .build import NetworkSpec, build_network, grid_spec

FIG1_NAME = "fig1"

# name, start (x, y), end (x, y) in m: the road runs from one crossroads (or dead end) centre to the next.
FIG1_ROADS: tuple[tuple[str, tuple[int, int], tuple[int, int]], ...] = (
    ("r1", (-100, 0), (-100, 100)),
    ("r2", (-100, 100), (-100, 200)),
    ("r3", (-100, 300), (-100, 400)),
    ("r4", (0, 500), (0, 400)),
    ("r5", (0, 300), (0, 200)),
    ("r6", (100, 100), (100, 200)),
    ("r7", (0, 100), (0, 0)),
    ("r8", (100, 0), (100, 100)),
    ("r9", (100, 200), (100, 300)),
    ("r10", (0, 200), (0, 100)),
    ("r11", (-100, 200), (-100, 300)),
    ("r12", (100, 400), (100, 500)),
    ("r13", (0, 400), (0, 300)),
    ("r14", (-100, 400), (-100, 500)),
    ("r15", (0, 100), (100, 100)),
    ("r16", (100, 300), (100, 400)),
    ("r17", (200, 500), (200, 400)),
    ("r18", (200, 400), (200, 300)),
    ("r19", (200, 300), (200, 200)),
    ("r20", (200, 100), (200, 0)),
    ("r21", (200, 200), (200, 100)),
    ("r22", (300, 200), (200, 200)),
    ("r23", (-200, 100), (-100, 100)),
    ("r24", (-100, 100), (0, 100)),
    ("r25", (100, 100), (200, 100)),
    ("r26", (200, 100), (300, 100)),
    ("r27", (200, 200), (100, 200)),
    ("r28", (100, 200), (0, 200)),
    ("r29", (0, 200), (-100, 200)),
    ("r30", (-100, 200), (-200, 200)),
    ("r31", (-200, 300), (-100, 300)),
    ("r32", (-100, 300), (0, 300)),
    ("r33", (0, 300), (100, 300)),
    ("r34", (100, 300), (200, 300)),
    ("r35", (200, 300), (300, 300)),
    ("r36", (300, 400), (200, 400)),
    ("r37", (200, 400), (100, 400)),
    ("r38", (100, 400), (0, 400)),
    ("r39", (0, 400), (-100, 400)),
    ("r40", (-100, 400), (-200, 400)),
)
SINGLE_LANE_ROADS = ("r22",)  # lambda_{22-0}
PAPER_ROUTES = (("r1", "r6"), ("r17", "r13"), ("r16", "r14"), ("r10", "r20"), ("r11", "r15"))


def fig1_spec() -> NetworkSpec:
    """The Fig. 1 reconstruction as a NetworkSpec (traffic lights at every crossroads)."""
    grid = grid_spec(4, 4, origin=(-100.0, 100.0), name=FIG1_NAME)
    xy = {n.id: (round(n.x), round(n.y)) for n in grid.nodes}
    by_ends = {(xy[r.from_node], xy[r.to_node]): r for r in grid.roads}
    roads = []
    for name, start, end in FIG1_ROADS:
        road = by_ends[(start, end)]
        roads.append(replace(road, name=name, num_lanes=1 if name in SINGLE_LANE_ROADS else road.num_lanes))
    return replace(grid, roads=tuple(roads))


def build_fig1(out_dir: str | os.PathLike) -> Path:
    """Write the Fig. 1 sources and `fig1.net.xml` into `out_dir`; returns the .net.xml path."""
    return build_network(fig1_spec(), out_dir)


def _checkout_net() -> Path:
    return Path(__file__).resolve().parents[2] / "networks" / FIG1_NAME / f"{FIG1_NAME}.net.xml"


def fig1_net_path() -> Path:
    """The bundled Fig. 1 network file.

    In a source checkout (or an editable install) this is `networks/fig1/fig1.net.xml`. A
    non-editable install has no `networks/` folder: the network is then built once with the same
    generator into `$XDG_CACHE_HOME/sumo-crossroads/<version>/fig1/` (default
    `~/.cache/sumo-crossroads/<version>/fig1/`) and that file is returned from then on.
    """
    bundled = _checkout_net()
    if bundled.is_file():
        return bundled
    cache_root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    cached = cache_root / "sumo-crossroads" / __version__ / FIG1_NAME / f"{FIG1_NAME}.net.xml"
    if cached.is_file():
        return cached
    return build_fig1(cached.parent)

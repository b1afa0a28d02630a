"""`sumo-crossroads network fig1|grid` and `sumo-crossroads route`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..fileio import check_output_target
from .build import DEFAULT_JUNCTION_RADIUS_M, JUNCTION_TYPES, TLS_TYPES, build_network, grid_spec, plain_xml
from .fig1 import build_fig1, fig1_spec
from .roads import load_network
from .routing import shortest_route


def register(subparsers) -> None:
    net = subparsers.add_parser("network", help="build a network of one-way roads with netconvert")
    kinds = net.add_subparsers(dest="network_kind", metavar="KIND", required=True)

    fig1 = kinds.add_parser(
        "fig1",
        help="the paper's Fig. 1 map (reconstruction): sources and fig1.net.xml",
        description="Write fig1.nod.xml, fig1.edg.xml, fig1.con.xml, fig1.netccfg and fig1.net.xml.",
    )
    fig1.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    fig1.set_defaults(func=_cmd_fig1)

    grid = kinds.add_parser(
        "grid",
        help="a Manhattan grid of one-way roads r1..rN",
        description=(
            "A ROWS x COLS grid of four-way crossroads joined by one-way roads in alternating "
            "directions; each street continues one road past the outer crossroads to a dead end. "
            "Writes grid<R>x<C>.{nod,edg,con}.xml, .netccfg and .net.xml into DIR."
        ),
    )
    grid.add_argument("--rows", type=int, required=True, help="number of crossroads rows (>= 1)")
    grid.add_argument("--cols", type=int, required=True, help="number of crossroads columns (>= 1)")
    grid.add_argument("--length", type=float, default=100.0, help="road length, crossroads centre to centre, m (default 100)")
    grid.add_argument("--lanes", type=int, default=2, help="lanes per road (default 2)")
    grid.add_argument("--lane-width", type=float, default=3.0, help="lane width, m (default 3)")
    grid.add_argument(
        "--junction-type",
        choices=JUNCTION_TYPES,
        default="traffic_light",
        help="SUMO junction type of the crossroads (default traffic_light)",
    )
    grid.add_argument(
        "--tls-type",
        choices=TLS_TYPES,
        default="actuated",
        help="traffic-light programs when --junction-type is traffic_light: actuated (default) or static",
    )
    grid.add_argument(
        "--junction-radius",
        type=float,
        default=DEFAULT_JUNCTION_RADIUS_M,
        help=f"netconvert's junction turning radius, m (default {DEFAULT_JUNCTION_RADIUS_M})",
    )
    grid.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    grid.set_defaults(func=_cmd_grid)

    route = subparsers.add_parser(
        "route",
        help="shortest road sequence between two roads (Dijkstra)",
        description="Shortest route from road FROM to road TO; the cost is the sum of the departure roads' lengths.",
    )
    route.add_argument("origin", metavar="FROM", help="departure road, e.g. r11")
    route.add_argument("destination", metavar="TO", help="destination road, e.g. r15")
    route.add_argument("--net", metavar="NET", help="SUMO .net.xml or .net.xml.gz (default: the bundled Fig. 1 map)")
    route.add_argument("--json", action="store_true", help='print {"route": [...], "turns": [...], "cost": ...}')
    route.set_defaults(func=_cmd_route)


def _check_targets(spec, out_dir: str) -> None:
    """Refuse before building when an output path is a directory, a device or a symlink."""
    for name in [*plain_xml(spec), f"{spec.name}.net.xml"]:
        check_output_target(Path(out_dir) / name)


def _cmd_fig1(args: argparse.Namespace) -> int:
    _check_targets(fig1_spec(), args.out)
    print(build_fig1(args.out))
    return 0


def _cmd_grid(args: argparse.Namespace) -> int:
    spec = grid_spec(
        args.rows,
        args.cols,
        length=args.length,
        lanes=args.lanes,
        lane_width=args.lane_width,
        junction_type=args.junction_type,
        tls_type=args.tls_type,
        junction_radius=args.junction_radius,
    )
    _check_targets(spec, args.out)
    print(build_network(spec, args.out))
    return 0


def _cmd_route(args: argparse.Namespace) -> int:
    route = shortest_route(load_network(args.net), args.origin, args.destination)
    if args.json:
        print(json.dumps(route.to_json_dict()))
    else:
        print(route)
        print(f"cost {route.cost:g} m")
    return 0

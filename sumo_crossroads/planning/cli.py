"""`sumo-crossroads plan FROM TO`: route -> lane plan -> path, as text, plan.json and a figure."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ..fileio import check_output_target, write_atomic
from .params import PlannerParams

_DEFAULTS = PlannerParams()


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a continuous-curvature path from road FROM to road TO",
        description=(
            "Shortest route from road FROM to road TO, the lane plan (right turns from the rightmost lane, "
            "left turns from the leftmost, lane changes before the turns) and one G2 path of lines, clothoids "
            "and arcs from the departure position to the end of road TO. Prints the maneuvers."
        ),
    )
    p.add_argument("origin", metavar="FROM", help="departure road (edge id), e.g. r11")
    p.add_argument("destination", metavar="TO", help="destination road (edge id), e.g. r15")
    p.add_argument("--net", metavar="NET", help="SUMO .net.xml or .net.xml.gz (default: the bundled Fig. 1 map)")
    p.add_argument("--out", metavar="JSON", help="write route, maneuvers, params and samples every --ds m to this file")
    p.add_argument("--plot", metavar="PNG", help="draw the path on the map and its curvature into this PNG")
    p.add_argument("--depart-pos", type=float, default=None, metavar="M",
                   help="start this many m along the departure lane (default 0: the start of road FROM)")
    p.add_argument("--depart-lane", type=int, default=None, metavar="INDEX",
                   help="SUMO lane index (0 = rightmost) to start on (default: the lane the first maneuver needs)")
    p.add_argument("--turn-xc", type=float, default=_DEFAULTS.turn_xc, metavar="M",
                   help=f"xc of a junction turn: half its chord, m (default {_DEFAULTS.turn_xc:g})")
    p.add_argument("--lane-change-length", type=float, default=_DEFAULTS.lane_change_length, metavar="M",
                   help=f"longitudinal length of one lane change, m (default {_DEFAULTS.lane_change_length:g})")
    p.add_argument("--lane-change-gap", type=float, default=_DEFAULTS.lane_change_gap, metavar="M",
                   help="straight line after each lane change before the next maneuver, m "
                        f"(default {_DEFAULTS.lane_change_gap:g})")
    p.add_argument("--kappa-max", type=float, default=_DEFAULTS.kappa_max, metavar="1/M",
                   help=f"curvature bound |kappa| <= kappa_max, 1/m (default {_DEFAULTS.kappa_max:g})")
    p.add_argument("--max-sharpness", type=float, default=_DEFAULTS.max_sharpness, metavar="1/M2",
                   help=f"bound on every clothoid's |d kappa / d s|, 1/m^2 (default {_DEFAULTS.max_sharpness:g})")
    p.add_argument("--reroutes", type=int, default=_DEFAULTS.reroutes, metavar="N",
                   help="other routes to try when the shortest one's path does not fit at a junction or on a road "
                        f"(default {_DEFAULTS.reroutes}; 0: only the shortest route)")
    p.add_argument("--ds", type=float, default=0.1, metavar="M", help="sample spacing in --out, m (default 0.1)")
    p.set_defaults(func=_cmd_plan)


def _cmd_plan(args: argparse.Namespace) -> int:
    from ..network import load_network
    from .planner import plan

    if not (math.isfinite(args.ds) and args.ds >= 1e-3):
        raise ValueError(f"--ds must be at least 0.001 m, got {args.ds}")
    for name in ("out", "plot"):
        value = getattr(args, name)
        if value is not None:
            if not Path(value).resolve().parent.is_dir():
                raise OSError(f"--{name}: directory of {value} does not exist")
            check_output_target(value)  # before planning: a device or symlink is refused at once
    params = PlannerParams(
        turn_xc=args.turn_xc,
        lane_change_length=args.lane_change_length,
        lane_change_gap=args.lane_change_gap,
        kappa_max=args.kappa_max,
        max_sharpness=args.max_sharpness,
        reroutes=args.reroutes,
    )
    network = load_network(args.net)
    result = plan(network, args.origin, args.destination, params, args.depart_pos, args.depart_lane)
    data = result.to_json_dict(network, ds=args.ds) if args.out else None
    if args.out:
        write_atomic(args.out, json.dumps(data))
    if args.plot:
        from .plot import plot_plans

        write_atomic(args.plot, lambda tmp: plot_plans(network, [result], tmp))
    print(f"route {result.route}")
    print(f"path {result.path.length:.2f} m, {len(result.path.primitives)} primitives")
    for m in result.maneuvers:
        where = m.road if m.road is not None else f"junction {m.junction}"
        lanes = f"{m.from_road}_{m.from_lane} -> {m.to_road}_{m.to_lane}"
        print(f"  {m.kind:<11} {where:<16} {lanes:<20} s {m.s_start:8.2f} .. {m.s_end:8.2f} m  |kappa| <= {m.peak_kappa:.4f}")
    return 0

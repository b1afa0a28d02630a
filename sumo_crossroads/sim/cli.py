"""`sumo-crossroads run` (one co-simulation) and `sumo-crossroads demo` (the paper end to end)."""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from ..control import MODELS, ActuatorParams, MpcParams
from ..signals import exit_status, received
from ..cli import whole_number
from .scenario import RunConfig, RunResult, run_scenario


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a number from 0 to 1 (a share of the vehicles), got {text}")
    return value


def _sumo_args(text: str) -> tuple[str, ...]:
    try:
        return tuple(shlex.split(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"cannot split {text!r} into SUMO options: {exc}") from None


def _add_run_options(p: argparse.ArgumentParser, traffic: int | None, seed: int) -> None:
    p.add_argument("--traffic", type=whole_number(0), default=traffic, metavar="N",
                   help="number of background vehicles (randomTrips.py + duarouter, fringe to fringe, "
                        "departing evenly over --traffic-duration; default 0 with a config or route "
                        "files, which then come on top of their demand; else %(default)s)")
    p.add_argument("--traffic-duration", type=_positive_float, default=100.0, metavar="S",
                   help="background vehicles depart over the first S seconds (default 100)")
    p.add_argument("--seed", type=int, default=seed,
                   help="seed of SUMO and of the background traffic (default %(default)s)")
    p.add_argument("--speed", type=_positive_float, default=3.0, metavar="V",
                   help="the ego's set speed, m/s, at most 70: the most its speed profile allows "
                        "(paper: 3, constant; default 3)")
    p.add_argument("--lateral-accel", type=_positive_float, default=2.0, metavar="A",
                   help="the speed profile keeps the lateral acceleration within A m/s^2 (default 2); "
                        "it also keeps the steering rate within the vehicle's limit and the speed within "
                        "SUMO's lane speed limits, braking and accelerating ahead")
    p.add_argument("--model", choices=MODELS, default="paper",
                   help="vehicle model of the plant and the MPC: paper (Eq. 8 as printed) or bicycle "
                        "(rear-axle kinematic bicycle); default paper")
    p.add_argument("--actuator", action="store_true",
                   help="beyond the paper: a steering actuator in the plant (0.5 rad/s rate limit, 0.1 s lag)")
    p.add_argument("--actuator-mpc", action="store_true",
                   help="with --actuator: the MPC predicts the actuator's lag (its state augmented with the "
                        "wheels' angle) instead of assuming the wheels take each command at once")
    p.add_argument("--max-time", type=_positive_float, default=None, metavar="S",
                   help="stop after S simulated seconds (default: 3x the path's driving time + 120 s)")
    p.add_argument("--lateral-resolution", type=_positive_float, default=0.8, metavar="M",
                   help="SUMO sublane resolution, m, so traffic sees the ego across lanes (default 0.8)")
    p.add_argument("--no-sublane", action="store_true",
                   help="use SUMO's plain lane model instead of the sublane model (faster, less safe)")
    p.add_argument("--fcd", choices=("ego", "all", "none"), default="ego",
                   help="vehicles recorded in fcd.xml (default ego)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    p.add_argument("--gui", action="store_true", help="run sumo-gui (over traci) instead of headless libsumo")
    p.add_argument("--traci", action="store_true", help="headless SUMO over a traci socket instead of libsumo")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is shown only on a terminal anyway)")
    p.add_argument("--step-length", type=_positive_float, default=None, metavar="S",
                   help="SUMO's step length, s (default: the MPC's 0.05 s, or the config's); the controller "
                        "runs its own period within each step")
    p.add_argument("--depart", type=_non_negative_float, default=None, metavar="T",
                   help="the ego enters at SUMO time T s (default: at once)")
    p.add_argument("--depart-pos", type=_non_negative_float, default=None, metavar="M",
                   help="the ego starts M m along its departure road (default 0)")
    p.add_argument("--sumo-args", type=_sumo_args, default=(), metavar='"..."',
                   help='further SUMO options, passed through, e.g. --sumo-args "--begin 10 --end 500"')


def _config(args, **overrides) -> RunConfig:
    if args.actuator_mpc and not args.actuator:
        raise ValueError("--actuator-mpc models the steering actuator of --actuator: give both")
    scenario = getattr(args, "sumocfg", None) or getattr(args, "route_files", None)
    traffic = args.traffic if args.traffic is not None else (0 if scenario else _DEFAULT_TRAFFIC)
    values = dict(
        net=args.net, traffic=traffic, step_length_s=args.step_length, depart_s=args.depart,
        depart_pos_m=args.depart_pos, sumo_args=args.sumo_args, traffic_duration_s=args.traffic_duration, seed=args.seed,
        speed_mps=args.speed, lateral_accel_mps2=args.lateral_accel, model=args.model, backend="traci" if (args.traci or args.gui) else "libsumo",
        gui=args.gui, max_time_s=args.max_time, fcd=args.fcd, figures=not args.no_figures,
        lateral_resolution_m=None if args.no_sublane else args.lateral_resolution,
        actuator=ActuatorParams() if args.actuator else None,
    )
    if args.actuator_mpc:
        values["mpc"] = MpcParams(actuator=ActuatorParams())
    values.update(overrides)
    return RunConfig(**values)


_DEFAULT_TRAFFIC = 0  # `run`'s random trips without a scenario of the user's


def _summary_row(name: str, r: RunResult) -> str:
    m = r.metrics
    err = m.get("max_abs_lateral_error_m", float("nan"))
    rms = m.get("rms_lateral_error_m", float("nan"))
    return (f"{name:<16} {m['parameters']['traffic']:>7d} {str(m['reached_destination']):>8} "
            f"{err:>9.3f} {rms:>8.3f} {m.get('ego_time_s', float('nan')):>8.1f} {m['steps']:>6d} "
            f"{m['collisions_ego']:>7d} {m['collisions_total']:>6d} {m['wall_time_loop_s']:>7.2f}")


_HEADER = (f"{'run':<16} {'traffic':>7} {'arrived':>8} {'max|e| m':>9} {'rms e m':>8} {'time s':>8} "
           f"{'steps':>6} {'ego col':>7} {'all col':>6} {'wall s':>7}")


def _mtime(out_dir: str) -> int | None:
    """metrics.json's modification time (None when absent): it changes only once a run started."""
    try:
        return os.stat(os.path.join(out_dir, "metrics.json")).st_mtime_ns
    except OSError:
        return None


def _interrupted(out_dir: str, started: int | None, exc: BaseException) -> int:
    """Say how a signal left the run directory (the earlier run's outputs, or this run's so far)."""
    if _mtime(out_dir) != started:
        print(f"interrupted: SUMO closed, outputs so far in {out_dir}", file=sys.stderr)
    else:
        print(f"interrupted before the run started: {out_dir} is as it was", file=sys.stderr)
    return exit_status(exc)


def _cmd_run(args) -> int:
    if args.take_over is None and (args.origin is None or args.destination is None):
        raise ValueError("give FROM and TO, or --take-over VEH_ID")
    if args.take_over is not None and args.origin is not None:
        raise ValueError("with --take-over the ego drives the vehicle's route: leave out FROM and TO")
    if args.take_over is not None and args.depart is not None:
        raise ValueError("with --take-over the ego departs at the vehicle's time: leave out --depart")
    if args.share_speed is not None and not args.ego_share:
        raise ValueError("--share-speed is the set speed of the --ego-share egos: give --ego-share too")
    name = f"{args.origin}-{args.destination}" if args.take_over is None else f"take-over-{args.take_over}"
    ends = {} if args.take_over is not None else dict(origin=args.origin, destination=args.destination)
    cfg = _config(args, **ends, out_dir=args.out or f"runs/{name}", sumocfg=args.sumocfg,
                  route_files=tuple(args.route_files or ()), additional_files=tuple(args.additional_files or ()),
                  take_over=args.take_over, ego_share=args.ego_share, share_speed_mps=args.share_speed)
    started = _mtime(cfg.out_dir)
    try:
        result = run_scenario(cfg, progress=False if args.quiet else None)
    except Exception:
        if received() is None:
            raise
        return _interrupted(cfg.out_dir, started, received())  # the signal, surfaced as another exception
    except KeyboardInterrupt as exc:
        return _interrupted(cfg.out_dir, started, exc)
    if received() is not None:  # a signal Python swallowed late in the run: its outputs are whole
        print(f"interrupted: SUMO closed, outputs in {cfg.out_dir}", file=sys.stderr)
        return exit_status(received())
    print(_HEADER)
    m = result.metrics
    print(_summary_row(f"{m['origin']}->{m['destination']}", result))
    print(f"outputs: {result.out_dir}")
    m = result.metrics
    if not m["reached_destination"] and m.get("stuck"):
        st = m["stuck"]
        print(f"error: the ego was stuck ({st['reason']}{', waiting for ' + st['foe'] if st['foe'] else ''}) "
              f"at s = {st['s_m']:.1f} m for {st['since_s']:.0f} s; the run ended at t = {st['t_s']:.1f} s",
              file=sys.stderr)
        return 1
    if not m["reached_destination"]:
        print(f"error: the ego did not reach {m['destination']} within {cfg.max_time_s or 'the'} "
              f"simulated time (progress {m.get('ego_progress_m', 0.0):.1f} of {m['path_length_m']:.1f} m)",
              file=sys.stderr)
        return 1
    fleet = m.get("fleet")
    if fleet is not None:
        worst = fleet["worst_max_abs_lateral_error_m"]
        print(f"egos: {fleet['egos']} of {fleet['chosen']} chosen ({fleet['left_to_sumo']} left to SUMO), "
              f"{fleet['arrived']} arrived, {fleet['collisions_any_ego']} collision(s) involving an ego, worst "
              f"max|e| {'n/a' if worst is None else f'{worst:.3f} m'} (egos.csv)")
    if m["collisions_ego"]:
        print(f"error: {m['collisions_ego']} collision(s) involving the ego (see metrics.json's ego_collisions)", file=sys.stderr)
        return 1
    if fleet is not None and fleet["collisions_any_ego"]:
        print(f"error: {fleet['collisions_any_ego']} collision(s) involving the egos (see collisions.xml, egos.csv)",
              file=sys.stderr)
        return 1
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    base = _config(args)
    try:
        results = run_demo(args.out, traffic=args.traffic, seed=args.seed,
                           base=base, progress=False if args.quiet else None)
    except KeyboardInterrupt as exc:
        print(f"interrupted: SUMO closed, outputs so far in {args.out}", file=sys.stderr)
        return exit_status(exc)
    print("Silva, Caldas, Grassi (2017) on the Fig. 1 network, r11 -> r15, "
          f"{base.speed_mps:g} m/s, model {base.model}")
    print(_HEADER)
    for name, r in results.items():
        print(_summary_row(name, r))
    print(f"figures and runs: {args.out}/ (fig1_map, fig2_digraph_r15, fig8_paths, fig9_curvature; "
          "r11-r15/ and r11-r15-traffic/ with Figs. 11-14, metrics.json, trajectory.csv, fcd.xml)")
    bad = [n for n, r in results.items() if not r.metrics["reached_destination"] or r.metrics["collisions_ego"]]
    return 1 if bad else 0


def register(subparsers) -> None:
    run = subparsers.add_parser(
        "run", help="drive the MPC ego from FROM to TO in SUMO (moveToXY) among background traffic",
        description=(
            "Plan the route (Dijkstra) and the continuous-curvature path from road FROM to road TO, "
            "start SUMO (headless libsumo by default), add seeded background traffic, and drive the "
            "ego with the MPC, placing it every step with moveToXY. Writes metrics.json, "
            "trajectory.csv, plan.json, fcd.xml, collisions.xml, tripinfo.xml, statistics.xml, ssm.xml "
            "(SUMO's SSM device on the ego), background.rou.xml, sumo.log and PNG figures into --out. Exit status: 0 when the ego arrived without a collision, 1 when "
            "it did not arrive in time, was stuck or collided, 2 on bad input or a SUMO error, 130 on Ctrl-C (SIGINT), 143 on SIGTERM. "
            "SUMO's teleporting stays as you have it (its default --time-to-teleport 300, or your config's; "
            '--sumo-args "--time-to-teleport -1" turns it off): SUMO clears gridlocks of its own vehicles, '
            "and the ego's run ends as stuck before SUMO would teleport the ego."))
    run.add_argument("origin", metavar="FROM", nargs="?", help="departure road (edge id, e.g. r11)")
    run.add_argument("destination", metavar="TO", nargs="?", help="destination road (edge id, e.g. r15)")
    run.add_argument("-n", "--net", default=None, metavar="NET",
                     help="SUMO .net.xml (default: the config's, else the bundled Fig. 1 network)")
    run.add_argument("-c", "--sumocfg", default=None, metavar="FILE",
                     help="a SUMO configuration: its net, routes, additional files, begin, end, step length and "
                          "other options (paths relative to the file)")
    run.add_argument("-r", "--route-files", action="append", metavar="FILE",
                     help="your own demand: a SUMO route file, added to the config's (may be repeated)")
    run.add_argument("-a", "--additional-files", action="append", metavar="FILE",
                     help="a SUMO additional file (detectors, lights, vTypes...), added to the config's "
                          "(may be repeated)")
    run.add_argument("--take-over", default=None, metavar="VEH_ID",
                     help="the ego replaces vehicle VEH_ID of the route files: its route and depart time "
                          "(the vehicle is not inserted); FROM and TO are then not given")
    run.add_argument("--ego-share", type=_share, default=0.0, metavar="F",
                     help="mixed traffic: the share F (0 to 1) of the other vehicles (--traffic and the route "
                          "files' vehicles with a depart time; a choice seeded by --seed) is driven by MPC egos too, "
                          "each on its own route from its own depart time; a vehicle whose route cannot be planned "
                          "stays SUMO-driven and is counted. The run goes on until every ego has arrived or ended; "
                          "egos.csv gets a row per ego and metrics.json the fleet's totals (default 0)")
    run.add_argument("--share-speed", type=_positive_float, default=None, metavar="V",
                     help="the set speed of the --ego-share egos, m/s, at most 70 (default: --speed); e.g. "
                          "the background's speed, so that the egos drive as the vehicles they took over")
    run.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/FROM-TO)")
    _add_run_options(run, traffic=None, seed=42)
    run.set_defaults(func=_cmd_run)

    demo = subparsers.add_parser(
        "demo", help="the paper end to end on the bundled Fig. 1 network",
        description=(
            "Draw Figs. 1, 2, 8 and 9, then drive r11 -> r15 in SUMO without traffic (Figs. 11-14) "
            "and among background traffic, and print a summary table. Exit status 1 if the ego did "
            "not arrive or collided in either run."))
    demo.add_argument("--out", default="demo", metavar="DIR", help="output directory (default demo)")
    demo.set_defaults(net=None)
    _add_run_options(demo, traffic=150, seed=1)
    demo.set_defaults(func=_cmd_demo)

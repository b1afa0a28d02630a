"""Figs. 11-14 for the planner's r11 -> r15 path on the Fig. 1 network at 3 m/s (no SUMO) and the
measured lateral errors of both models.

    python tools/track_demo.py [--out DIR] [--speed 3.0]
"""

from __future__ import annotations

import argparse
import os
import sys

from sumo_crossroads.control import MODELS, ActuatorParams, MpcParams, r11_r15_like_path, track
from sumo_crossroads.control.plot import write_track_result_figures
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan


def paper_path():
    """(path, source): the planner's r11 -> r15 path on the Fig. 1 network."""
    return plan(load_network(fig1_net_path()), "r11", "r15").path, "planner r11->r15 on Fig. 1"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/control", help="directory for the PNG figures")
    parser.add_argument("--speed", type=float, default=3.0, help="constant speed in m/s")
    parser.add_argument("--actuator", action="store_true",
                        help="also report runs with a steering actuator (rate 0.5 rad/s, lag 0.1 s) in the plant, "
                             "tracked by the plain MPC, with its rate constraint, and with the MPC that "
                             "predicts the actuator's lag (MpcParams.actuator)")
    args = parser.parse_args(argv)
    path, source = paper_path()
    print(f"{source}: {path.length:.1f} m at {args.speed} m/s")
    for model in MODELS:
        r = track(path, speed=args.speed, model=model)
        files = write_track_result_figures(r, path, args.out, prefix=f"{model}_fig")
        print(f"{model}: max |lateral error| {r.max_abs_error:.3f} m, RMS {r.rms_error:.3f} m, "
              f"failed solves {r.failed_solves}; figures {', '.join(os.path.basename(f) for f in files)}")
        if args.actuator:
            act = ActuatorParams(rate_limit_rad_s=0.5, time_constant_s=0.1)
            for label, mpc in (("actuator", MpcParams()),
                               ("actuator + MPC rate constraint", MpcParams(steering_rate_limit_rad_s=0.5)),
                               ("actuator + MPC actuator model", MpcParams(actuator=act)),
                               ("actuator + MPC actuator model + rate constraint",
                                MpcParams(actuator=act, steering_rate_limit_rad_s=0.5))):
                a = track(path, speed=args.speed, model=model, actuator=act, mpc=mpc)
                print(f"  {label}: max {a.max_abs_error:.3f} m, RMS {a.rms_error:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

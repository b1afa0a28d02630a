"""Draw the paper's maneuvers: turns (xc 5 m, kappa_max 0.2) of several deflections with their
corner lines, the 3 m / 15 m lane change, and the curvature along the worked 90 degree turn.

    /work/venv/bin/python tools/fig_geometry.py [--out docs/figures/geometry]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sumo_crossroads.geometry import Pose, lane_change, turn  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "figures" / "geometry"),
                        help="output directory (default docs/figures/geometry)")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    fig, (ax_turn, ax_lc, ax_k) = plt.subplots(1, 3, figsize=(13, 4.2))
    start = Pose(0.0, 0.0, math.pi / 2)
    for deflection in (math.pi / 4, math.pi / 2, 3 * math.pi / 4, -math.pi / 2):
        path = turn(start, deflection, 5.0, 0.2)
        _, x, y, _, _ = path.sample(0.05)
        corner = 5.0 / math.cos(deflection / 2)
        ax_turn.plot([0, 0, path.end_pose.x], [0, corner, path.end_pose.y], ":", color="0.6", lw=0.8)
        ax_turn.plot(x, y, label=f"{math.degrees(deflection):.0f} deg, {path.length:.2f} m")
    ax_turn.set(title="turns, xc = 5 m, kappa_max = 0.2 1/m", xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax_turn.legend(fontsize=8)
    for offset in (3.0, -3.0):
        path = lane_change(Pose(0.0, 0.0, 0.0), offset, 15.0, 0.2)
        _, x, y, _, kappa = path.sample(0.05)
        ax_lc.plot(x, y, label=f"offset {offset:+.0f} m, {path.length:.2f} m")
    ax_lc.set(title="lane changes over 15 m", xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax_lc.legend(fontsize=8)
    for label, path in (("90 deg turn", turn(start, math.pi / 2, 5.0, 0.2)),
                        ("lane change +3 m", lane_change(Pose(0.0, 0.0, 0.0), 3.0, 15.0, 0.2))):
        s, _, _, _, kappa = path.sample(0.01)
        ax_k.plot(s, kappa, label=label)
    ax_k.axhline(0.2, color="0.6", ls=":", lw=0.8)
    ax_k.set(title="curvature (continuous, 0 at both ends)", xlabel="s (m)", ylabel="kappa (1/m)")
    ax_k.legend(fontsize=8)
    fig.tight_layout()
    target = out / "maneuvers.png"
    fig.savefig(target, dpi=90)
    print(target)


if __name__ == "__main__":
    main()

"""Our Figs. 8 and 9: the paper's four routes on the Fig. 1 map and their curvature against distance.

    /work/venv/bin/python tools/fig_planning.py [--out docs/figures]

writes fig8_paths.png and fig9_curvature.png (100 dpi).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sumo_crossroads.network import PAPER_ROUTES, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.planning.plot import plot_curvature, plot_paths

FIG8_ROUTES = PAPER_ROUTES[:4]  # r1->r6, r17->r13, r16->r14, r10->r20


def main(out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    network = load_network()
    plans = [plan(network, a, b) for a, b in FIG8_ROUTES]
    fig8, fig9 = out / "fig8_paths.png", out / "fig9_curvature.png"
    plot_paths(network, plans, fig8, window=(-150, 250, -10, 510),
               title="Planned paths on the Fig. 1 map (xc 5 m, lane change 15 m, |\u03ba| \u2264 0.2 1/m)")
    plot_curvature(plans, fig9)
    return [fig8, fig9]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "figures",
                        help="output directory (default docs/figures)")
    for p in main(parser.parse_args().out):
        print(p)

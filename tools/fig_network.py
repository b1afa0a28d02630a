"""Draw the Fig. 1 map (whole, and one crossroads close up) and the Fig. 2 digraph around r15.

    /work/venv/bin/python tools/fig_network.py [--out networks/fig1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.network.plot import plot_digraph, plot_map


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "networks" / "fig1"),
                        help="output directory (default networks/fig1)")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    network = load_network(fig1_net_path())
    plot_map(network, out / "fig1_map.png", "Fig. 1 (reconstruction): one-way roads r_i, 2 lanes of 3 m (r22: 1)")
    plot_map(network, out / "fig1_crossroads.png", "Crossroads at (-100, 100): lanes and allowed movements",
             window=(-145.0, -55.0, 55.0, 145.0), lane_labels=True)
    plot_digraph(network, "r15", out / "fig2_digraph_r15.png")
    for name in ("fig1_map.png", "fig1_crossroads.png", "fig2_digraph_r15.png"):
        print(out / name)


if __name__ == "__main__":
    main()

"""The map of a run: the network, the planned path and the path the ego drove in SUMO."""

from __future__ import annotations

import os

import numpy as np

from ..network import RoadNetwork
from ..planning import Plan


def plot_driven(network: RoadNetwork, p: Plan, x, y, file: str | os.PathLike, dpi: int = 110) -> None:
    """Write a PNG of the network around the route with the planned path (dashed) and the
    guiding point's driven trajectory (x, y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..network.plot import draw_network

    _, px, py, _, _ = p.path.sample(0.5)
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_network(ax, network)
    ax.plot(px, py, "k--", lw=1.0, label="planned path", zorder=3)
    ax.plot(x, y, color="tab:red", lw=1.5, label="driven (SUMO)", zorder=4)
    ax.plot(px[:1], py[:1], "go", ms=6, zorder=5, label="start")
    ax.plot(px[-1:], py[-1:], "rs", ms=6, zorder=5, label="end")
    pad = 25.0
    xs, ys = np.r_[px, x], np.r_[py, y]
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    ax.set(xlabel="x (m)", ylabel="y (m)",
           title=f"{p.route.roads[0]} \u2192 {p.route.roads[-1]}: planned and driven path")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(file, dpi=dpi)
    plt.close(fig)

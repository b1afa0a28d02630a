"""Figures of plans: paths on the map (the paper's Fig. 8) and curvature against distance (Fig. 9)."""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from ..network import RoadNetwork
from ..network.plot import draw_network
from .planner import Plan

_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(p: Plan) -> str:
    return f"{p.route.roads[0]} \u2192 {p.route.roads[-1]}"


def _draw_paths(ax, network, plans, labels, window) -> None:
    draw_network(ax, network)
    for i, p in enumerate(plans):
        _, x, y, _, _ = p.path.sample(0.5)
        color = _COLORS[i % len(_COLORS)]
        ax.plot(x, y, color=color, lw=1.8, zorder=5, label=labels[i])
        ax.plot(x[0], y[0], "o", color=color, ms=5, zorder=6)
        ax.annotate("", xy=(x[-1], y[-1]), xytext=(x[-3], y[-3]), zorder=6,
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.5, mutation_scale=12))
    xs = np.concatenate([p.path.sample(1.0)[1] for p in plans])
    ys = np.concatenate([p.path.sample(1.0)[2] for p in plans])
    if window is None:
        pad = 25.0
        window = (xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad)
    ax.set_xlim(window[0], window[1])
    ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)


def plot_paths(network: RoadNetwork, plans: Sequence[Plan], path: str | os.PathLike,
               labels: Sequence[str] | None = None, window=None, title: str | None = None, dpi: int = 100) -> None:
    """The planned paths on the map (Fig. 8)."""
    plt = _pyplot()
    labels = labels or [f"path {i + 1}: {_label(p)}" for i, p in enumerate(plans)]
    fig, ax = plt.subplots(figsize=(6.5, 7.5))
    _draw_paths(ax, network, plans, labels, window)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _draw_curvature(ax, p: Plan, color: str, label: str) -> None:
    s, _, _, _, kappa = p.path.sample(0.1)
    ax.plot(s, kappa, color=color, lw=1.2, label=label)
    k = p.params.kappa_max
    ax.axhline(k, color="0.5", lw=0.7, ls="--")
    ax.axhline(-k, color="0.5", lw=0.7, ls="--")
    ax.set_ylim(-1.25 * k, 1.25 * k)
    ax.set_ylabel("\u03ba (1/m)")
    ax.grid(True, color="0.9", lw=0.5)
    ax.legend(loc="upper right", fontsize=8)


def plot_curvature(plans: Sequence[Plan], path: str | os.PathLike, labels: Sequence[str] | None = None,
                   dpi: int = 100) -> None:
    """Curvature against distance along each path, one panel per path (Fig. 9); dashed: +-kappa_max."""
    plt = _pyplot()
    labels = labels or [f"path {i + 1}: {_label(p)}" for i, p in enumerate(plans)]
    fig, axes = plt.subplots(len(plans), 1, figsize=(7, 1.7 * len(plans) + 0.6), sharex=True, squeeze=False)
    for i, (ax, p) in enumerate(zip(axes[:, 0], plans)):
        _draw_curvature(ax, p, _COLORS[i % len(_COLORS)], labels[i])
    axes[-1, 0].set_xlabel("s (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_plans(network: RoadNetwork, plans: Sequence[Plan], path: str | os.PathLike, dpi: int = 100) -> None:
    """The CLI's figure: paths on the map (left), their curvature (right)."""
    plt = _pyplot()
    labels = [_label(p) for p in plans]
    fig = plt.figure(figsize=(12, 6))
    ax_map = fig.add_subplot(1, 2, 1)
    _draw_paths(ax_map, network, plans, labels, None)
    for i, p in enumerate(plans):
        ax = fig.add_subplot(len(plans), 2, 2 * i + 2)
        _draw_curvature(ax, p, _COLORS[i % len(_COLORS)], labels[i])
        ax.set_xlabel("s (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)

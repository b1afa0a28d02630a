"""Figures of a network: the map with road labels and lane arrows (Fig. 1), the road digraph (Fig. 2)."""

from __future__ import annotations

import math
import os

import numpy as np

from .roads import RoadNetwork

_TURN_ANGLE = {"s": 0.0, "l": math.pi / 2, "r": -math.pi / 2, "L": math.pi / 4, "R": -math.pi / 4}


def _axes(figsize):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=figsize)
    return fig, ax


def _lane_arrows(ax, lane, directions, size: float) -> None:
    """Road-marking arrows near the lane's end: one stroke per allowed movement."""
    shape = np.asarray(lane.getShape())[:, :2]
    p, q = shape[-2], shape[-1]
    heading = math.atan2(q[1] - p[1], q[0] - p[0])
    fwd = np.array([math.cos(heading), math.sin(heading)])
    base = q - fwd * (2.2 * size)
    stem = base + fwd * size
    ax.plot(*np.c_[base, stem], color="white", lw=1.0, solid_capstyle="butt", zorder=3)
    for d in sorted(directions):
        turn = heading + _TURN_ANGLE.get(d, 0.0)
        tip_dir = np.array([math.cos(turn), math.sin(turn)])
        ax.annotate(
            "",
            xy=stem + tip_dir * 1.1 * size,
            xytext=stem,
            arrowprops=dict(arrowstyle="-|>", color="white", lw=1.0, mutation_scale=9, shrinkA=0, shrinkB=0),
            zorder=3,
        )


def _lane_polygon(shape: np.ndarray, width: float) -> np.ndarray:
    d = np.diff(shape, axis=0)
    normals = np.c_[-d[:, 1], d[:, 0]] / np.linalg.norm(d, axis=1, keepdims=True)
    vertex_normals = np.vstack([normals[:1], (normals[:-1] + normals[1:]) / 2, normals[-1:]])
    left = shape + vertex_normals * width / 2
    right = shape - vertex_normals * width / 2
    return np.vstack([left, right[::-1]])


def draw_network(ax, network: RoadNetwork, color: str = "0.8") -> None:
    """Junctions and the roads' lanes as filled shapes, dashed white lines between lanes."""
    from matplotlib.patches import Polygon

    net = network.net
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            ax.add_patch(Polygon(np.asarray(shape)[:, :2], closed=True, color=color, lw=0, zorder=1))
    for road in network.roads.values():
        lanes = network.edge(road.name).getLanes()
        shapes = []
        for lane in lanes:
            shape = np.asarray(lane.getShape())[:, :2]
            shape = shape[np.r_[True, np.hypot(*np.diff(shape, axis=0).T) > 1e-6]]
            shapes.append(shape)
            if len(shape) >= 2:
                ax.add_patch(Polygon(_lane_polygon(shape, lane.getWidth()), closed=True, color=color, lw=0, zorder=1))
        for a, b in zip(shapes, shapes[1:]):
            if len(a) == len(b) >= 2:
                ax.plot(*((a + b) / 2).T, color="white", lw=0.6, dashes=(3, 3), zorder=2)


def _visible_centre(shape: np.ndarray, window) -> np.ndarray | None:
    """Middle of the part of a polyline inside the window, None if none of it is."""
    xmin, xmax, ymin, ymax = window
    seg = np.linalg.norm(np.diff(shape, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    t = np.linspace(0.0, s[-1], 201)
    pts = np.c_[np.interp(t, s, shape[:, 0]), np.interp(t, s, shape[:, 1])]
    inside = (pts[:, 0] > xmin) & (pts[:, 0] < xmax) & (pts[:, 1] > ymin) & (pts[:, 1] < ymax)
    if not inside.any():
        return None
    return pts[np.flatnonzero(inside)[inside.sum() // 2]]


def plot_map(
    network: RoadNetwork,
    path: str | os.PathLike,
    title: str | None = None,
    window: tuple[float, float, float, float] | None = None,
    lane_labels: bool = False,
) -> None:
    """The map: lanes, junctions, road labels r_i with their direction, lane-use arrows.

    `window` = (xmin, xmax, ymin, ymax) zooms in; `lane_labels` writes lambda_{i-j} on each lane.
    """
    net = network.net
    if window is None:
        xmin, ymin, xmax, ymax = net.getBoundary()
        xmin, xmax, ymin, ymax = xmin - 20, xmax + 20, ymin - 20, ymax + 20
    else:
        xmin, xmax, ymin, ymax = window
    span = max(xmax - xmin, ymax - ymin)
    scale = span / 540.0  # label sizes and offsets relative to the Fig. 1 view
    fig, ax = _axes((9, 9 * (ymax - ymin) / (xmax - xmin)))
    draw_network(ax, network, color="0.35")
    for road in network.roads.values():
        edge = network.edge(road.name)
        for lane in edge.getLanes():
            shape = np.asarray(lane.getShape())[:, :2]
            directions = {c.getDirection() for c in lane.getOutgoing()}
            if directions:
                _lane_arrows(ax, lane, directions, size=lane.getWidth())
            if lane_labels:
                j = road.paper_j(lane.getIndex())
                at = _visible_centre(shape, (xmin, xmax, ymin, ymax))
                if at is None:
                    continue
                ax.text(*at, road.lane_label(j).replace("lambda_", "\u03bb"), ha="center", va="center",
                        fontsize=8, color="white", rotation=math.degrees(road.direction) % 180, zorder=4)
        centre = _visible_centre(np.asarray(edge.getRawShape())[:, :2], (xmin, xmax, ymin, ymax))
        if centre is None:
            continue
        fwd = np.array([math.cos(road.direction), math.sin(road.direction)])
        left = np.array([-fwd[1], fwd[0]])
        half_width = road.num_lanes * edge.getLanes()[0].getWidth() / 2
        label_at = centre + left * (half_width + 9 * scale)
        ax.annotate(
            "",
            xy=label_at + fwd * 9 * scale,
            xytext=label_at - fwd * 9 * scale,
            arrowprops=dict(arrowstyle="-|>", color="tab:blue", lw=1.0, mutation_scale=8),
            zorder=4,
        )
        text = road.name if road.num_lanes > 1 else f"{road.name} (1 lane)"
        ax.text(*(label_at + left * 7 * scale), text, ha="center", va="center", fontsize=7, color="tab:blue",
                zorder=4, clip_on=True)
    ax.set_aspect("equal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.9", lw=0.5)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def plot_digraph(network: RoadNetwork, road: str, path: str | os.PathLike, radius: int = 1) -> None:
    """The road digraph within `radius` arcs of `road` (both ways), nodes at the roads' midpoints."""
    import networkx as nx

    network.road(road)
    graph = network.graph
    nodes = set(nx.ego_graph(graph, road, radius=radius, undirected=True))
    sub = graph.subgraph(nodes)
    pos = {n: np.asarray(network.edge(n).getRawShape())[:, :2].mean(axis=0) for n in sub}
    fig, ax = _axes((6, 3.6))
    colors = ["tab:orange" if n == road else "tab:blue" for n in sub]
    nx.draw_networkx_nodes(sub, pos, ax=ax, node_color=colors, node_size=900)
    nx.draw_networkx_labels(sub, pos, ax=ax, font_color="white", font_size=9)
    nx.draw_networkx_edges(sub, pos, ax=ax, arrows=True, arrowsize=16, node_size=900, connectionstyle="arc3,rad=0.12")
    labels = {(a, b): f"{d['weight']:g} m, {d['direction']}" for a, b, d in sub.edges(data=True)}
    nx.draw_networkx_edge_labels(sub, pos, edge_labels=labels, ax=ax, font_size=7, connectionstyle="arc3,rad=0.12")
    ax.set_title(f"Road digraph around {road}: arc cost = departure road's length, turn letter")
    ax.title.set_fontsize(9)
    ax.set_aspect("equal")
    ax.margins(0.15)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=130)

"""The paper end to end on the bundled Fig. 1 network: Figs. 1, 2, 8, 9, the r11 -> r15 tracking
in SUMO without traffic (Figs. 11-14) and the same route among background traffic."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..network import PAPER_ROUTES, load_network
from ..network.plot import plot_digraph, plot_map
from ..planning import plan
from ..planning.plot import plot_curvature, plot_paths
from .scenario import RunConfig, RunResult, run_scenario

FIG8_ROUTES = PAPER_ROUTES[:4]  # r1->r6, r17->r13, r16->r14, r10->r20


def paper_figures(network, out_dir: Path) -> list[Path]:
    """Figs. 1, 2 (the map, the digraph around r15), 8 and 9 (the four planned paths and their
    curvature) as PNGs in out_dir."""
    files = [out_dir / n for n in ("fig1_map.png", "fig2_digraph_r15.png", "fig8_paths.png", "fig9_curvature.png")]
    plot_map(network, files[0], "Fig. 1 (reconstruction): one-way roads r_i, 2 lanes of 3 m (r22: 1)")
    plot_digraph(network, "r15", files[1])
    plans = [plan(network, a, b) for a, b in FIG8_ROUTES]
    plot_paths(network, plans, files[2], window=(-150, 250, -10, 510),
               title="Fig. 8: planned paths (xc 5 m, lane change 15 m, |\u03ba| \u2264 0.2 1/m)")
    plot_curvature(plans, files[3])
    return files


def run_demo(out_dir: str | Path = "demo", traffic: int = 150, seed: int = 1,
             base: RunConfig = RunConfig(), progress: bool | None = None) -> dict[str, RunResult]:
    """Write the paper's figures into out_dir (unless base.figures is False) and run r11 -> r15
    in SUMO twice: alone (out_dir/r11-r15) and among `traffic` background vehicles
    (out_dir/r11-r15-traffic)."""
    out_dir = Path(out_dir)
    network = load_network(base.net_path)
    runs = {
        "alone": replace(base, out_dir=str(out_dir / "r11-r15"), traffic=0, seed=seed),
        "traffic": replace(base, out_dir=str(out_dir / "r11-r15-traffic"), traffic=traffic, seed=seed),
    }
    if base.figures:
        out_dir.mkdir(parents=True, exist_ok=True)
        paper_figures(network, out_dir)
    return {name: run_scenario(cfg, network, progress) for name, cfg in runs.items()}

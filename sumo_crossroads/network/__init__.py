"""The network stage: the Fig. 1 map and grids (plain XML -> netconvert), roads and lanes with the
paper's naming (r_i, lambda_{i-j}), the road digraph (Fig. 2) and Dijkstra routing."""

from .build import (NetworkSpec, build_dead_end, build_netgenerate_grid, build_network, build_random, build_spider,
                    grid_spec, sumo_example_networks)
from .fig1 import PAPER_ROUTES, build_fig1, fig1_net_path, fig1_spec
from .roads import Road, RoadNetwork, load_network
from .routing import Route, shortest_route

__all__ = [
    "NetworkSpec",
    "PAPER_ROUTES",
    "Road",
    "RoadNetwork",
    "Route",
    "build_dead_end",
    "build_fig1",
    "build_grid",
    "build_netgenerate_grid",
    "build_network",
    "build_random",
    "build_spider",
    "fig1_net_path",
    "fig1_spec",
    "grid_spec",
    "load_network",
    "shortest_route",
    "sumo_example_networks",
]


def build_grid(out_dir, rows: int, cols: int, **kwargs):
    """Build a `rows` x `cols` one-way grid (see `grid_spec`) into `out_dir`; returns the .net.xml path."""
    return build_network(grid_spec(rows, cols, **kwargs), out_dir)

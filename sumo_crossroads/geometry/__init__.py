"""Continuous-curvature path geometry (no SUMO): clothoid trigonometry, line/clothoid/arc
primitives in closed form, `Path`, and the paper's turn and lane-change maneuvers."""

from .clothoid import HalfTurn, cosc, dcosc, dsinc, min_xc, sinc, solve_half_turn
from .maneuvers import lane_change, min_lane_change_length, turn
from .path import Arc, Clothoid, Line, Path, Pose
from .gears import GearedPath
from .turnaround import three_point_turn, u_turn

__all__ = [
    "Arc", "Clothoid", "GearedPath", "HalfTurn", "Line", "Path", "Pose",
    "cosc", "dcosc", "dsinc", "lane_change", "min_lane_change_length", "min_xc", "sinc", "solve_half_turn",
    "three_point_turn", "turn", "u_turn",
]

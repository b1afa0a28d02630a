"""Figures 11-14 of the paper from plain arrays (a TrackResult, or a SUMO run's own trajectory)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def fig11_paths(x, y, path_x, path_y, title="Driven and reference path"):
    """Fig. 11: the driven guiding-point path over the reference path."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(path_x, path_y, "k--", lw=1.0, label="reference")
    ax.plot(x, y, "r-", lw=1.0, label="vehicle")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    return fig


def fig12_error(distance, lateral_error, title="Absolute lateral error"):
    """Fig. 12: |lateral error| over the distance travelled along the path."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(distance, np.abs(lateral_error), "b-", lw=1.0)
    ax.set(xlabel="distance (m)", ylabel="|lateral error| (m)", title=title)
    ax.grid(True, alpha=0.3)
    return fig


def _vehicle_and_reference(distance, value, value_ref, ylabel, title):
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(distance, value_ref, "k--", lw=1.0, label="reference")
    ax.plot(distance, value, "r-", lw=1.0, label="vehicle")
    ax.set(xlabel="distance (m)", ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def fig13_heading(distance, theta, theta_ref, title="Heading"):
    """Fig. 13: the vehicle's heading and the reference heading."""
    return _vehicle_and_reference(distance, theta, theta_ref, "heading (rad)", title)


def fig14_curvature(distance, kappa, kappa_ref, title="Curvature"):
    """Fig. 14: the curvature driven (from the steering) and the reference curvature."""
    return _vehicle_and_reference(distance, kappa, kappa_ref, "curvature (1/m)", title)


def write_tracking_figures(out_dir, *, s, x, y, theta, theta_ref, kappa, kappa_ref, lateral_error,
                           path_x, path_y, prefix="fig", dpi=110) -> list[str]:
    """Write Figs. 11-14 as PNGs into out_dir; returns the file names written."""
    os.makedirs(out_dir, exist_ok=True)
    figs = {
        "11_paths": fig11_paths(x, y, path_x, path_y),
        "12_lateral_error": fig12_error(s, lateral_error),
        "13_heading": fig13_heading(s, theta, theta_ref),
        "14_curvature": fig14_curvature(s, kappa, kappa_ref),
    }
    written = []
    for name, fig in figs.items():
        file = os.path.join(out_dir, f"{prefix}{name}.png")
        fig.tight_layout()
        fig.savefig(file, dpi=dpi)
        plt.close(fig)
        written.append(file)
    return written


def write_track_result_figures(result, path, out_dir, prefix="fig", ds=0.5) -> list[str]:
    """Figs. 11-14 for a TrackResult on `path` (a geometry Path)."""
    _, px, py, _, _ = path.sample(ds)
    return write_tracking_figures(
        out_dir, s=result.s, x=result.x, y=result.y, theta=result.theta, theta_ref=result.theta_ref,
        kappa=result.kappa, kappa_ref=result.kappa_ref, lateral_error=result.lateral_error,
        path_x=px, path_y=py, prefix=prefix)

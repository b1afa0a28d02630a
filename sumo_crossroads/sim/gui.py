"""sumo-gui helpers: the ego's planned path drawn as a polygon, and the view tracking the ego."""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from .sumo import traci_errors

DEFAULT_VIEW = "View #0"
PATH_COLOR = (30, 144, 255, 255)
PATH_SAMPLE_M = 1.0


def show_path(sim, polygon_id: str, path, color=PATH_COLOR, line_width_m: float = 0.3, layer: int = 10) -> None:
    """Draw `path` (a geometry Path or GearedPath) as an open polygon `polygon_id` (sampled every
    PATH_SAMPLE_M; sumo-gui shows it, headless SUMO keeps it as a shape)."""
    _s, x, y, _theta, _kappa = path.sample(PATH_SAMPLE_M)
    shape = [(float(a), float(b)) for a, b in zip(np.asarray(x), np.asarray(y))]
    try:
        sim.polygon.add(polygon_id, shape, color, fill=False, layer=layer, lineWidth=line_width_m)
    except traci_errors(sim) as exc:
        raise SimulationError(f"SUMO refused the path polygon {polygon_id!r}: {exc}") from None


def track(sim, veh_id: str, view: str = DEFAULT_VIEW, zoom: float | None = 400.0) -> None:
    """Let the gui view follow vehicle `veh_id` (it must be in the simulation), at `zoom` percent."""
    try:
        sim.gui.trackVehicle(view, veh_id)
        if zoom is not None:
            sim.gui.setZoom(view, zoom)
    except traci_errors(sim) as exc:
        raise SimulationError(f"sumo-gui cannot track {veh_id!r} in {view!r}: {exc}") from None

"""The planner's parameters: the paper's values as defaults (Section 5: xc 5 m, lane change 15 m,
|kappa| <= 0.2 1/m)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class PlannerParams:
    """turn_xc: xc of a junction turn, m (the turn starts xc / cos(deflection / 2) before the corner);
    lane_change_length: longitudinal length of one lane change, m; lane_change_gap: straight line
    between consecutive lane changes and after the last one before the turn, m (shrunk to 0 on a
    short road before the lane changes are shortened); kappa_max: curvature bound, 1/m;
    vclass: the SUMO vehicle class whose lanes may be driven; reroutes: how many other routes plan()
    tries when a route's path cannot be planned at one of its junctions or roads (0: none);
    max_sharpness: bound on every clothoid's |d kappa / d s|, 1/m^2 (a turn or lane change
    that would need sharper clothoids is made larger where there is room, else refused);
    max_via_deviation_m: a junction crossed farther than this from the connection's internal lane
    is planned along the internal lane instead, where that can be planned (SUMO maps a vehicle
    onto its lanes by distance: far from them, the ego is off the network for its followers);
    near_lane_clearance_m: where another connection's internal lane that SUMO lets be driven at
    the same time as the ego's (no foe of it: two opposite left turns passing beside each other)
    comes nearer the ego's internal lane than this (centre line to centre line), the path may come
    no nearer that lane than its own lane does, less a few centimetres, else the junction is
    planned along the internal lane (SUMO does not keep such cars apart from the ego); 0: no
    such check, m."""

    turn_xc: float = 5.0
    lane_change_length: float = 15.0
    lane_change_gap: float = 5.0
    kappa_max: float = 0.2
    vclass: str = "passenger"
    reroutes: int = 4
    max_sharpness: float = 0.3
    max_via_deviation_m: float = 1.0
    near_lane_clearance_m: float = 2.1

    def __post_init__(self) -> None:
        for name in ("turn_xc", "lane_change_length", "kappa_max", "max_sharpness", "max_via_deviation_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
                raise ValueError(f"PlannerParams.{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("lane_change_gap", "near_lane_clearance_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
                raise ValueError(f"PlannerParams.{name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not (isinstance(self.vclass, str) and self.vclass):
            raise ValueError(f"PlannerParams.vclass must be a SUMO vehicle class name, got {self.vclass!r}")
        if not (isinstance(self.reroutes, int) and not isinstance(self.reroutes, bool) and self.reroutes >= 0):
            raise ValueError(f"PlannerParams.reroutes must be an integer >= 0, got {self.reroutes!r}")

    def to_json_dict(self) -> dict:
        return asdict(self)

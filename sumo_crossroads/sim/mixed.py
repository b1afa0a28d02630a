"""Mixed traffic: a seeded share of the route files' vehicles driven by MPC egos (the penetration
rate), each on its own route with its own plan, stepped by one EgoFleet. The chosen vehicles are
taken out of the route files SUMO reads and added as egos at their own depart times; a vehicle
whose route cannot be planned stays in them, SUMO-driven, and is counted."""

from __future__ import annotations

import csv
import math
import os
import random
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CrossroadsError
from ..fileio import write_atomic
from ..planning import Plan
from .demand import DemandVehicle, find_vehicle
from .driver import MpcDriver
from .ego import EgoVehicle
from .lanes_along import plan_lane_track
from .safety import SpeedParams

FLEET_TYPE = "fleet_ego"  # the vType of the share's egos (the main ego's "ego" carries the SSM device)
FLEET_COLOR = (255, 140, 0, 255)
EGOS_FILE = "egos.csv"
EGOS_COLUMNS = ("id", "route", "depart_s", "arrived", "max_abs_lateral_error_m", "rms_lateral_error_m", "collisions",
                "travel_time_s", "stopped_time_s", "insertion_delay_s", "stuck")


def check_share(share) -> float:
    """The share as a float in [0, 1]; ValueError otherwise."""
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not (0.0 <= share <= 1.0):
        raise ValueError(f"ego share must be a number from 0 to 1, got {share!r}")
    return float(share)


def demand_ids(route_files: Sequence[str | os.PathLike]) -> list[tuple[str, Path]]:
    """(id, file) of every vehicle and trip of the route files with a depart time in seconds, in
    file order (a flow's vehicles, triggered departs and the like are left out: they cannot be
    taken over)."""
    out = []
    for file in route_files:
        try:
            root = ET.parse(file).getroot()
        except (OSError, ET.ParseError):
            continue  # find_vehicle and SUMO report the broken file
        for el in root:
            if el.tag in ("vehicle", "trip") and el.get("id"):
                try:
                    float(el.get("depart", ""))
                except ValueError:
                    continue
                out.append((el.get("id"), Path(file)))
    return out


def choose(route_files: Sequence[str | os.PathLike], share: float, seed: int,
           exclude: Sequence[str] = ()) -> list[DemandVehicle]:
    """round(share x n) of the n vehicles of the route files (a seeded choice), ordered by depart time."""
    ids = [(v, f) for v, f in demand_ids(route_files) if v not in set(exclude)]
    k = int(round(check_share(share) * len(ids)))
    picked = random.Random(seed).sample(ids, k)
    vehicles = [find_vehicle([f], v) for v, f in picked]
    return sorted(vehicles, key=lambda d: (d.depart_s, d.veh_id))


def write_without_many(file: str | os.PathLike, veh_ids: set[str], out_file: str | os.PathLike) -> None:
    """A copy of route file `file` without the vehicles or trips `veh_ids`."""
    tree = ET.parse(file)
    root = tree.getroot()
    for el in list(root):
        if el.tag in ("vehicle", "trip") and el.get("id") in veh_ids:
            root.remove(el)
    write_atomic(Path(out_file), lambda tmp: tree.write(tmp, encoding="UTF-8", xml_declaration=True))


@dataclass
class FleetPlan:
    """The share's vehicles: those planned (DemandVehicle, Plan) and those left to SUMO (id -> why)."""

    planned: list[tuple[DemandVehicle, Plan]] = field(default_factory=list)
    unplanned: dict[str, str] = field(default_factory=dict)
    chosen: int = 0


def plan_fleet(vehicles: Sequence[DemandVehicle], plan_one) -> FleetPlan:
    """Plan each vehicle with `plan_one(vehicle) -> Plan`; a CrossroadsError leaves it to SUMO."""
    out = FleetPlan(chosen=len(vehicles))
    for vehicle in vehicles:
        try:
            out.planned.append((vehicle, plan_one(vehicle)))
        except CrossroadsError as exc:
            out.unplanned[vehicle.veh_id] = str(exc)
    return out


def make_ego(sim, vehicle: DemandVehicle, p: Plan, network, config, profile_of) -> EgoVehicle:
    """The MPC ego that takes over `vehicle` on plan p (run config `config`: model, vehicle, MPC,
    the share's set speed; `profile_of(plan, network, track)` its speed profile)."""
    driver = MpcDriver(p.path, config.model, config.vehicle, config.mpc, config.actuator, p.lane_changes)
    track = plan_lane_track(p, network, driver.path_front_offset_m)
    profile = profile_of(p, network, track)
    ego = EgoVehicle(sim, vehicle.veh_id, p.edges, driver, body=config.vehicle,
                     speed=SpeedParams(set_speed_mps=config.share_set_speed_mps), lane_track=track,
                     speed_profile=profile, type_id=FLEET_TYPE, color=FLEET_COLOR)
    ego.plan = p
    ego.time_limit_s = 3.0 * profile.driving_time_s + 120.0
    return ego


def ego_row(ego: EgoVehicle, collisions: int) -> dict:
    """egos.csv's row of one ego: its tracking (the driver's lateral offsets of the placed states from
    its path), collisions, travel time (departure to arrival, or to its last placement), standing time."""
    tr = ego.trajectory()
    row = {"id": ego.veh_id, "route": " ".join(ego.route_edges), "depart_s": round(ego.t_requested, 3),
           "arrived": bool(ego.arrived), "max_abs_lateral_error_m": None, "rms_lateral_error_m": None,
           "collisions": collisions, "travel_time_s": None, "stopped_time_s": None,
           "insertion_delay_s": round(float(ego.insertion_delay_s), 3) if ego.departed else None,
           "stuck": ego.stuck["reason"] if ego.stuck else ""}
    if tr["t"].size:
        err = np.abs(ego.driver.lateral_offsets(tr["x"], tr["y"], tr["theta"], tr["s"]))
        row["max_abs_lateral_error_m"] = float(err.max())
        row["rms_lateral_error_m"] = float(np.sqrt(np.mean(err ** 2)))
        end = ego.t_arrived if getattr(ego, "t_arrived", None) is not None else float(tr["t"][-1])
        row["travel_time_s"] = round(end - ego.t_departed, 3)
        row["stopped_time_s"] = round(float(np.count_nonzero(np.abs(tr["v"]) < 0.05) * ego.dt), 3)
    return row


def fleet_totals(rows: list[dict], fleet_plan: FleetPlan, refused: dict[str, str], collisions_any_ego: int,
                 main_max_error: float | None) -> dict:
    """metrics.json's `fleet`: the share's egos and their totals (collisions involving any ego,
    the main one included; worst error over all egos, the main one included)."""
    errors = [r["max_abs_lateral_error_m"] for r in rows if r["max_abs_lateral_error_m"] is not None]
    if main_max_error is not None:
        errors.append(main_max_error)
    return {
        "chosen": fleet_plan.chosen,
        "egos": len(rows),
        "arrived": sum(1 for r in rows if r["arrived"]),
        "stuck": sum(1 for r in rows if r["stuck"]),
        "left_to_sumo": len(fleet_plan.unplanned) + len(refused),
        "unplanned": dict(sorted(fleet_plan.unplanned.items())),
        "refused": dict(sorted(refused.items())),
        "collisions_any_ego": collisions_any_ego,
        "ego_collisions": sum(r["collisions"] for r in rows),
        "worst_max_abs_lateral_error_m": max(errors, default=None),
        "worst_rms_lateral_error_m": max((r["rms_lateral_error_m"] for r in rows
                                          if r["rms_lateral_error_m"] is not None), default=None),
    }


def write_egos_csv(file: Path, rows: list[dict]) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=EGOS_COLUMNS)
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if r[k] is None else round(r[k], 6) if isinstance(r[k], float) and math.isfinite(r[k])
                                else r[k]) for k in EGOS_COLUMNS})

    write_atomic(file, write)

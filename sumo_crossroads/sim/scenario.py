"""One co-simulation run, end to end: plan the route and path on a network, start SUMO with
(optional) seeded background traffic, drive the MPC ego via moveToXY until it arrives, and record
everything into a run directory (metrics.json, trajectory.csv, plan.json, fcd.xml,
collisions.xml, the background route file and the figures). The `run` and `demo` commands call
`run_scenario`; so can a user."""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import os
import shutil
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import osqp

from ..control import MODELS, ActuatorParams, MpcParams, VehicleParams, vehicle_model
from ..errors import CrossroadsError, OutputError, SimulationError
from ..fileio import TEMP_PREFIX, DirLock, check_output_target, write_atomic
from ..network import RoadNetwork, fig1_net_path, load_network
from ..network.routing import Route
from ..planning import Plan, PlannerParams, plan, plan_route
from ..signals import interrupt, received
from .driver import MpcDriver
from .ego import EgoVehicle
from .fleet import EgoFleet
from .mixed import EGOS_FILE, FleetPlan, check_share, choose, ego_row, fleet_totals, make_ego, plan_fleet, \
    write_egos_csv, write_without_many
from .gui import show_path, track
from .lanes_along import LaneTrack, plan_lane_track
from .safety import SpeedParams
from .speed_profile import DEFAULT_LATERAL_ACCEL_MPS2, SpeedProfile, check_set_speed, plan_speed_profile
from .demand import DemandVehicle, find_vehicle, write_without
from .sumo import (COLLISION_FILE, FCD_FILE, SSM_FILE, STATISTICS_FILE, SUMO_LOG_FILE, TRIPINFO_FILE, SumoConfig,
                   close_sumo, read_sumocfg, resync, start_sumo, sumo_command, traci_errors)
from .traffic import BACKGROUND_FILE, background_traffic

EGO_ID = "ego"
_OSQP_SIGINT = int(osqp.SolverStatus.OSQP_SIGINT)
DEMAND_FILE = "demand.rou.xml"  # the route file of a taken-over vehicle, without it
OPTIONAL = {"optional": True}  # RunMetrics field metadata: None means "not measured in this run"
TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "phi", "v", "s", "x_ref", "y_ref", "theta_ref",
                      "kappa_ref", "lateral_error")


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on. `net` None is the bundled Fig. 1 network (or the net of
    `sumocfg`, a SUMO configuration whose options SUMO reads: routes, additional files, begin,
    end, step length...); `route_files` and `additional_files` are added to the config's.
    `ego_share` (0 to 1): that share of the route files' and the background traffic's vehicles
    (a seeded choice) is driven by MPC egos on their own routes besides the ego (sim.mixed), at
    the set speed `share_speed_mps` (None: the ego's `speed_mps`).
    `depart_s`: the ego enters at this SUMO time (None: at once); `depart_pos_m`: where on the
    origin road it starts. `take_over`: the ego replaces that vehicle of the route files (its
    route and depart time; the vehicle is not inserted; origin and destination are then its
    route's). `step_length_s` None: the MPC's period, or the config's step length (SUMO's
    default 1 s) with a config. `max_time_s` None allows 3x the time the path takes at its speed
    profile plus 120 s, from the ego's departure. `speed_mps` is the set
    speed (0 < v <= 70 m/s), the most the speed profile allows anywhere; the profile keeps the
    lateral acceleration within `lateral_accel_mps2`."""

    origin: str = "r11"
    destination: str = "r15"
    net: str | None = None
    out_dir: str = "runs/r11-r15"
    traffic: int = 0
    traffic_duration_s: float = 100.0
    seed: int = 42
    speed_mps: float = 3.0
    lateral_accel_mps2: float = DEFAULT_LATERAL_ACCEL_MPS2
    model: str = "paper"
    backend: str = "libsumo"
    gui: bool = False
    max_time_s: float | None = None
    fcd: str = "ego"
    lateral_resolution_m: float | None = 0.8
    sumo_args: tuple[str, ...] = ()
    figures: bool = True
    step_length_s: float | None = None
    sumocfg: str | None = None
    route_files: tuple[str, ...] = ()
    additional_files: tuple[str, ...] = ()
    depart_s: float | None = None
    depart_pos_m: float | None = None
    take_over: str | None = None
    ego_share: float = 0.0
    share_speed_mps: float | None = None
    planner: PlannerParams = field(default_factory=PlannerParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    actuator: ActuatorParams | None = None

    def __post_init__(self) -> None:
        if isinstance(self.traffic, bool) or not isinstance(self.traffic, int) or self.traffic < 0:
            raise ValueError(f"traffic must be a whole number of vehicles >= 0, got {self.traffic!r}")
        check_set_speed(self.speed_mps)
        if not (isinstance(self.lateral_accel_mps2, (int, float)) and math.isfinite(self.lateral_accel_mps2)
                and self.lateral_accel_mps2 > 0):
            raise ValueError(f"lateral acceleration must be a positive number of m/s^2, got {self.lateral_accel_mps2!r}")
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.backend not in ("libsumo", "traci"):
            raise ValueError(f"backend must be 'libsumo' or 'traci', got {self.backend!r}")
        if self.gui and self.backend != "traci":
            raise ValueError("sumo-gui runs over a traci socket: use backend='traci' with gui=True")
        if self.max_time_s is not None and not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"max time must be a positive number of seconds, got {self.max_time_s!r}")
        if self.step_length_s is not None and not (isinstance(self.step_length_s, (int, float))
                                                   and math.isfinite(self.step_length_s) and 0 < self.step_length_s <= 10):
            raise ValueError(f"step length must be a number of seconds in (0, 10], got {self.step_length_s!r}")
        for name in ("route_files", "additional_files", "sumo_args"):
            object.__setattr__(self, name, tuple(str(f) for f in getattr(self, name)))
        for name in ("depart_s", "depart_pos_m"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name.removesuffix('_s').removesuffix('_m').replace('_', ' ')} must be a number "
                                 f">= 0, got {value!r}")
        if self.take_over is not None and self.depart_s is not None:
            raise ValueError("take_over departs at the vehicle's own time: give take_over or depart, not both")
        object.__setattr__(self, "ego_share", check_share(self.ego_share))
        if self.share_speed_mps is not None:
            check_set_speed(self.share_speed_mps)
        if not (math.isfinite(self.traffic_duration_s) and self.traffic_duration_s > 0):
            raise ValueError(f"traffic duration must be positive, got {self.traffic_duration_s!r}")
        if self.planner.kappa_max != self.vehicle.kappa_max:
            raise ValueError(f"planner kappa_max {self.planner.kappa_max} differs from the vehicle's "
                             f"{self.vehicle.kappa_max}")

    def to_json_dict(self) -> dict:
        d = asdict(self)
        d["net"] = str(self.net_path)
        return d

    @property
    def share_set_speed_mps(self) -> float:
        """The set speed of the share's egos: `share_speed_mps`, or the ego's own."""
        return self.speed_mps if self.share_speed_mps is None else self.share_speed_mps

    @property
    def sumo_config(self) -> SumoConfig | None:
        """The SumoConfig of `sumocfg` (None without one); SimulationError when it cannot be read."""
        return read_sumocfg(self.sumocfg) if self.sumocfg is not None else None

    @property
    def net_path(self) -> Path:
        if self.net is not None:
            return Path(self.net)
        if self.sumocfg is not None:
            net = self.sumo_config.net
            if net is None:
                raise SimulationError(f"SUMO configuration {self.sumocfg} names no net-file: give the net too")
            return net
        return Path(fig1_net_path())


@dataclass(frozen=True)
class RunMetrics:
    """What one run measured, written to metrics.json by `to_json_dict`. A metric is one field:
    add it here with its default and compute it in `measure`. Fields defaulting to None
    (`OPTIONAL`) exist only for some runs (the tracking metrics need a driven trajectory, figures a
    run with figures) and are left out of metrics.json when None."""

    reached_destination: bool
    interrupted: bool
    error: str | None
    origin: str
    destination: str
    route: list[str]
    path_length_m: float
    steps: int
    sim_time_s: float
    sumo_version: str
    wall_time_s: float
    wall_time_sumo_start_s: float
    wall_time_loop_s: float
    collisions_total: int
    collisions_ego: int
    ego_collisions: list[dict]
    failed_solves: int
    parameters: dict
    # SUMO's SSM device on the ego (ssm.xml): the extremes over its conflicts, null without any
    ssm_conflicts: int = 0
    min_ttc_s: float | None = None
    max_drac_mps2: float | None = None
    min_pet_s: float | None = None
    # SUMO's teleports of vehicles that waited too long (statistics.xml; its --time-to-teleport)
    sumo_teleports: int | None = field(default=None, metadata=OPTIONAL)
    # SUMO's step length and the controller's period within it (k periods of T' per step)
    step_length_s: float | None = field(default=None, metadata=OPTIONAL)
    controller_period_s: float | None = field(default=None, metadata=OPTIONAL)
    controller_periods_per_step: int | None = field(default=None, metadata=OPTIONAL)
    # the ego's tracking, when it drove at least one step
    max_abs_lateral_error_m: float | None = field(default=None, metadata=OPTIONAL)
    rms_lateral_error_m: float | None = field(default=None, metadata=OPTIONAL)
    max_abs_kappa_driven: float | None = field(default=None, metadata=OPTIONAL)
    max_lateral_accel_mps2: float | None = field(default=None, metadata=OPTIONAL)  # v times yaw rate
    max_steering_rate_rad_s: float | None = field(default=None, metadata=OPTIONAL)  # per controller period
    ego_time_s: float | None = field(default=None, metadata=OPTIONAL)
    ego_distance_m: float | None = field(default=None, metadata=OPTIONAL)
    ego_progress_m: float | None = field(default=None, metadata=OPTIONAL)
    ego_stopped_time_s: float | None = field(default=None, metadata=OPTIONAL)
    # why the ego stood: seconds by reason (insertion, light, leader, yield, gap) and the vehicles
    # behind each; the wait for SUMO's insertion check; `stuck` when no progress ended the run
    insertion_delay_s: float | None = field(default=None, metadata=OPTIONAL)
    stopped_time_by_reason_s: dict | None = field(default=None, metadata=OPTIONAL)
    stop_foes: dict | None = field(default=None, metadata=OPTIONAL)
    stuck: dict | None = field(default=None, metadata=OPTIONAL)
    # mixed traffic (ego_share > 0): the share's egos and their totals (sim.mixed.fleet_totals)
    fleet: dict | None = field(default=None, metadata=OPTIONAL)
    # the files written, filled in by `write_outputs`
    figures: list[str] | None = field(default=None, metadata=OPTIONAL)
    outputs: list[str] = field(default_factory=list)

    def to_json_dict(self) -> dict:
        """metrics.json: every field in order, optional ones only when set."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if not (f.metadata.get("optional") and getattr(self, f.name) is None)}

    @classmethod
    def from_json_dict(cls, data: dict) -> RunMetrics:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


@dataclass(frozen=True)
class RunResult:
    """The run's metrics, its trajectory columns and its plan."""

    run_metrics: RunMetrics
    trajectory: dict
    plan: Plan
    out_dir: Path

    @property
    def metrics(self) -> dict:
        """The metrics as written to metrics.json."""
        return self.run_metrics.to_json_dict()


def lane_changes_of(p: Plan) -> tuple[tuple[float, float, int], ...]:
    """`p.lane_changes` (kept for callers of the earlier function)."""
    return p.lane_changes


def _prepare_out_dir(out_dir: Path) -> list[Path]:
    """Create out_dir (and missing parents); return the folders created, deepest first."""
    created = []
    folder = out_dir.absolute()
    while not folder.exists() and folder != folder.parent:
        created.append(folder)
        folder = folder.parent
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimulationError(f"cannot create output directory {out_dir}: {exc.strerror or exc}") from None
    if not out_dir.is_dir():
        raise SimulationError(f"output directory {out_dir} is not a directory")
    if not os.access(out_dir, os.W_OK | os.X_OK):
        _remove_folders(created)
        raise SimulationError(f"output directory {out_dir} is not writable")
    return created


def _remove_folders(folders: list[Path]) -> None:
    """Remove the folders a failed run created (deepest first), as long as they are empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            break


def _write_json(file: Path, data) -> None:
    write_atomic(file, json.dumps(data, indent=1) + "\n")


# What a run writes into its directory: removed once the new run has started, so that no file of
# an earlier run in the same directory passes for this run's.
RUN_OUTPUTS = ("metrics.json", "trajectory.csv", "plan.json", "fcd.xml", "collisions.xml", "sumo.log",
               "background.rou.xml", EGOS_FILE, TRIPINFO_FILE, STATISTICS_FILE, SSM_FILE, DEMAND_FILE, "fig11_paths.png", "fig12_lateral_error.png", "fig13_heading.png",
               "fig14_curvature.png", "map_driven.png")
# What SUMO and the traffic generator write into the staging folder before the run has started.
STAGED_OUTPUTS = (FCD_FILE, COLLISION_FILE, SUMO_LOG_FILE, BACKGROUND_FILE, TRIPINFO_FILE, STATISTICS_FILE,
                  DEMAND_FILE)
# What SUMO creates only later (the SSM device's file, when the ego gets its device): moved from the
# staging folder once SUMO is closed.
LATE_OUTPUTS = (SSM_FILE,)


def _check_output_targets(out_dir: Path) -> None:
    """Every output path is absent or a regular file (not a directory, device or symlink)."""
    for name in RUN_OUTPUTS:
        check_output_target(out_dir / name)


def _replace_outputs_of_earlier_runs(out_dir: Path, stage: str, done: set[str]) -> None:
    """Move the staged outputs into out_dir over the earlier run's and remove the earlier run's
    other outputs; `done` (the names dealt with) lets a call cut short by a signal be resumed."""
    for name in STAGED_OUTPUTS:
        staged = os.path.join(stage, name)
        if name not in done and os.path.exists(staged):
            try:
                os.replace(staged, check_output_target(out_dir / name))
            except OSError as exc:
                raise OutputError(f"cannot write {out_dir / name}: {exc.strerror or exc}") from None
            done.add(name)
    for name in RUN_OUTPUTS:
        if name in done:
            continue
        try:
            (check_output_target(out_dir / name)).unlink(missing_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot remove {out_dir / name} of an earlier run: {exc.strerror or exc}") from None
        done.add(name)


def _check_sumo_output(file: Path, closing_tag: str) -> None:
    """SUMO ends a complete output with its closing tag; a full disk or a vanished folder leaves
    it cut short (SUMO does not report the failed write)."""
    try:
        with open(file, "rb") as fh:
            fh.seek(max(0, fh.seek(0, io.SEEK_END) - 256))
            tail = fh.read()
    except OSError as exc:
        raise OutputError(f"SUMO's output {file} cannot be read back: {exc.strerror or exc}") from None
    if not tail.rstrip().endswith(closing_tag.encode()):
        raise OutputError(f"SUMO's output {file} is incomplete (a full disk?): it does not end with {closing_tag}")


def read_collision_rows(file: Path) -> list[dict]:
    """The records of SUMO's collision-output (attributes collider, victim, time, ...)."""
    if not file.exists() or file.stat().st_size == 0:
        return []
    try:
        root = ET.parse(file).getroot()
    except ET.ParseError:  # a run cut short leaves the file unterminated
        text = file.read_text(errors="replace")
        root = ET.fromstring(text if text.rstrip().endswith("</collisions>") else text + "</collisions>")
    return [c.attrib for c in root.iter("collision")]


def read_collisions(file: Path, ego_id: str = EGO_ID) -> tuple[int, int, list[dict]]:
    """(total, involving the ego, the ego's collision records) from SUMO's collision-output."""
    rows = read_collision_rows(file)
    ego_rows = [r for r in rows if ego_id in (r.get("collider"), r.get("victim"))]
    return len(rows), len(ego_rows), ego_rows


def unseen_contacts(contacts: list[dict], sumo_rows: list[dict], ego_id: str = EGO_ID,
                    within_s: float = 1.0) -> list[dict]:
    """The ego's body contacts (sim.contact.BodyContacts) that SUMO's collision-output does not
    hold (no record of the ego and that foe within `within_s` of its time), as collision records:
    collider (the foe), victim (the ego), time, type "body overlap", lanes and depth_m."""
    seen = [(float(r.get("time", "nan")), {r.get("collider"), r.get("victim")}) for r in sumo_rows]
    out = []
    for c in contacts:
        if any(abs(t - c["time"]) <= within_s and {ego_id, c["foe"]} <= pair for t, pair in seen):
            continue
        out.append({"collider": c["foe"], "victim": ego_id, "time": c["time"], "type": "body overlap",
                    "lane": c["foe_lane"], "victim_lane": c["lane"], "depth_m": c["depth_m"]})
    return out


def read_teleports(file: Path) -> int | None:
    """SUMO's total of teleports from its statistic-output, None without that file."""
    if not file.exists() or file.stat().st_size == 0:
        return None
    try:
        teleports = ET.parse(file).getroot().find("teleports")
    except ET.ParseError as exc:
        raise OutputError(f"SUMO's statistics output {file} cannot be read: {exc}") from None
    return None if teleports is None else int(teleports.get("total", "0"))


def read_ssm(file: Path) -> dict:
    """From the SSM device's output: the number of conflicts and the least TTC, greatest DRAC and
    least PET over them (None where SUMO recorded none; a measure SUMO could not compute is NA)."""
    out = {"ssm_conflicts": 0, "min_ttc_s": None, "max_drac_mps2": None, "min_pet_s": None}
    if not file.exists() or file.stat().st_size == 0:
        return out
    try:
        root = ET.parse(file).getroot()
    except ET.ParseError as exc:
        raise OutputError(f"SUMO's SSM output {file} cannot be read: {exc}") from None
    values: dict[str, list[float]] = {"minTTC": [], "maxDRAC": [], "PET": []}
    for conflict in root.iter("conflict"):
        out["ssm_conflicts"] += 1
        for tag, found in values.items():
            for el in conflict.iter(tag):
                try:
                    value = float(el.get("value", "NA"))
                except ValueError:
                    continue
                if math.isfinite(value):
                    found.append(value)
    out["min_ttc_s"] = min(values["minTTC"], default=None)
    out["max_drac_mps2"] = max(values["maxDRAC"], default=None)
    out["min_pet_s"] = min(values["PET"], default=None)
    return out


def _trajectory_columns(ego: EgoVehicle, driver: MpcDriver, p: Plan, model) -> dict:
    tr = ego.trajectory()
    x_ref, y_ref, theta_ref, _phi_ref, kappa_ref, _psi = driver.reference_at(tr["s"])
    if tr["s"].size:
        offset = driver.lateral_offsets(tr["x"], tr["y"], tr["theta"], tr["s"])
    else:
        offset = np.zeros(0)
    cols = {"t": tr["t"], "x": tr["x"], "y": tr["y"], "theta": tr["theta"], "phi": tr["phi"],
            "v": tr["v"], "s": tr["s"], "x_ref": x_ref, "y_ref": y_ref, "theta_ref": theta_ref,
            "kappa_ref": kappa_ref, "lateral_error": np.asarray(offset, dtype=float)}
    cols["kappa"] = np.asarray(model.curvature(tr["phi"]), dtype=float)
    return cols


def lateral_accel(cols: dict) -> float:
    """The largest |v * yaw rate| between successive placements (v the speed that drove each
    step: trajectory.csv's v of the later row), 0 for fewer than two."""
    t, theta, v = cols["t"], cols["theta"], cols["v"]
    if t.size < 2:
        return 0.0
    dtheta = np.remainder(np.diff(theta) + np.pi, 2.0 * np.pi) - np.pi
    return float(np.max(np.abs(v[1:] * dtheta / np.diff(t))))


def _write_trajectory(file: Path, cols: dict) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TRAJECTORY_COLUMNS)
            w.writerows(np.column_stack([cols[c] for c in TRAJECTORY_COLUMNS]).round(6).tolist())

    write_atomic(file, write)


def _write_figures(out_dir: Path, cols: dict, p: Plan, network: RoadNetwork) -> list[str]:
    from ..control.plot import write_tracking_figures
    from .plot import plot_driven

    _s, px, py, _th, _k = p.path.sample(0.5)
    # drawn into a private folder, then each figure moved in whole
    tmp = tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}figures-", dir=out_dir)
    try:
        files = write_tracking_figures(
            tmp, s=cols["s"], x=cols["x"], y=cols["y"], theta=cols["theta"], theta_ref=cols["theta_ref"],
            kappa=cols["kappa"], kappa_ref=cols["kappa_ref"], lateral_error=cols["lateral_error"],
            path_x=px, path_y=py)
        names = [os.path.basename(f) for f in files]
        for name in names:
            os.replace(os.path.join(tmp, name), check_output_target(out_dir / name))
    except OSError as exc:
        raise OutputError(f"cannot write the figures into {out_dir}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    map_file = out_dir / "map_driven.png"
    write_atomic(map_file, lambda tmp_file: plot_driven(network, p, cols["x"], cols["y"], tmp_file))
    return names + [map_file.name]


class _Progress:
    """A one-line progress bar on a terminal's stderr; silent when stderr is not a TTY."""

    def __init__(self, total_m: float, enabled: bool | None = None):
        self.total = total_m
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._next = 0.0

    def update(self, t: float, s: float, v: float, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (now < self._next and not force):
            return
        self._next = now + 0.2
        frac = min(max(s / self.total, 0.0), 1.0)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f}%  t={t:7.2f} s  s={s:6.1f}/{self.total:.0f} m  v={v:4.2f} m/s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def sumo_version(sim) -> str:
    try:
        return str(sim.getVersion()[1])
    except Exception:  # noqa: BLE001 - version is informative only
        return "unknown"


def run_scenario(config: RunConfig = RunConfig(), network: RoadNetwork | None = None,
                 progress: bool | None = None) -> RunResult:
    """Run one scenario (see the module doc).

    Bad input, a SUMO start-up failure (SUMO's own message), a run directory in use by another
    run (it is locked while a run uses it) or a Ctrl-C / SIGTERM before SUMO has started raise
    before an earlier run's outputs in the directory are touched, leaving no new file behind:
    the traffic and SUMO's outputs go to a staging folder first and replace the earlier outputs
    only once SUMO has started. After that, a SUMO error mid-run raises SimulationError naming the
    simulation time, and a KeyboardInterrupt (Ctrl-C, or SIGTERM under the CLI) closes SUMO,
    writes metrics.json with "interrupted": true and is re-raised; either way SUMO's outputs are
    closed and complete. A failed write (a full disk, a vanished folder) is an OutputError naming
    the file."""
    run = start_run(config, network)
    try:
        try:
            drive = drive_run(run, progress)
        except KeyboardInterrupt as exc:  # in drive_run's last lines, or before its loop began
            close_sumo(run.sim)
            try:
                run.collect_late_outputs()
            except OutputError:
                pass  # the interrupt is the answer; metrics.json is still written below
            drive = run.outcome or DriveOutcome(ego=None, steps=0, sim_time_s=float("nan"),
                                                sumo_version="unknown", wall_loop_s=float("nan"))
            drive.interrupted, drive.interrupt = True, drive.interrupt or exc
        try:
            metrics, cols = measure(run, drive)
            metrics = write_outputs(run, metrics, cols)
        except (KeyboardInterrupt, Exception) as exc:  # while writing: metrics.json says so, without figures
            if not isinstance(exc, KeyboardInterrupt):
                if received() is None:
                    raise
                exc = received()  # the signal surfaced as another exception (in an import, say)
            drive.interrupted, drive.interrupt = True, drive.interrupt or exc
            metrics, cols = measure(run, drive)
            metrics = write_outputs(run, metrics, cols, figures=False)
    finally:
        run.release()
    if drive.interrupted:
        raise drive.interrupt or KeyboardInterrupt()
    if drive.error is not None:
        raise drive.error
    return RunResult(metrics, cols or {}, run.plan, run.out_dir)


@dataclass
class StartedRun:
    """A run whose plan is made and whose SUMO is running (`sim`), outputs going to `out_dir`."""

    config: RunConfig
    network: RoadNetwork
    plan: Plan
    driver: MpcDriver
    lane_track: LaneTrack
    profile: SpeedProfile
    out_dir: Path
    sim: object
    max_time_s: float
    wall0: float  # perf_counter at the start of the run
    wall_sumo_start_s: float
    wall_started: float  # perf_counter once SUMO is up
    lock: DirLock | None = None  # held until `release`
    depart_s: float | None = None  # SUMO time the ego is added at (None: at once)
    taken_over: DemandVehicle | None = None
    stage: str | None = None  # the staging folder, kept until SUMO is closed (LATE_OUTPUTS)
    outcome: DriveOutcome | None = None  # set by drive_run as soon as it begins
    interrupt: KeyboardInterrupt | None = None  # a signal while the run started: drive_run ends it at once
    fleet_plan: FleetPlan | None = None  # with ego_share > 0: the share's planned vehicles
    fleet_rows: list[dict] | None = None  # egos.csv's rows, set by `measure`

    def collect_late_outputs(self) -> None:
        """Move SUMO's late outputs from the staging folder into the run directory and remove the
        folder (once SUMO is closed)."""
        if self.stage is None:
            return
        try:
            for name in LATE_OUTPUTS:
                staged = os.path.join(self.stage, name)
                if os.path.exists(staged):
                    try:
                        os.replace(staged, check_output_target(self.out_dir / name))
                    except OSError as exc:
                        raise OutputError(f"cannot write {self.out_dir / name}: {exc.strerror or exc}") from None
        finally:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None

    def release(self) -> None:
        """End the run's hold on its directory (after drive_run closed SUMO)."""
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None
        if self.lock is not None:
            self.lock.release()
            self.lock = None


@dataclass
class DriveOutcome:
    """How the stepping loop ended."""

    ego: EgoVehicle | None
    steps: int
    sim_time_s: float
    sumo_version: str
    wall_loop_s: float
    interrupted: bool = False
    error: CrossroadsError | None = None
    interrupt: KeyboardInterrupt | None = None  # re-raised by run_scenario (its signal sets the exit status)
    fleet: EgoFleet | None = None  # with ego_share > 0: every ego, the main one included


def run_speed_profile(config: RunConfig, p: Plan, network: RoadNetwork, track: LaneTrack,
                      set_speed_mps: float | None = None) -> SpeedProfile:
    """The ego's speed profile along the plan's path for a run's config (its set speed, or
    set_speed_mps when given, lateral acceleration, model, steering rate limit and SUMO's lane
    speed limits)."""
    v = config.speed_mps if set_speed_mps is None else set_speed_mps
    return plan_speed_profile(p, network, track, SpeedParams(set_speed_mps=v), model=config.model,
                              vehicle=config.vehicle, lateral_accel_mps2=config.lateral_accel_mps2,
                              actuator=config.actuator)


def start_run(config: RunConfig, network: RoadNetwork | None = None) -> StartedRun:
    """Plan the route and path, lock the run directory, write the background traffic and start
    SUMO (both into a staging folder), then replace the outputs of an earlier run with the staged
    files and write plan.json. Anything failing before SUMO has started (bad input, SUMO's
    refusal, a KeyboardInterrupt) leaves the directory as it was. Release the lock with
    `StartedRun.release` once the run is over."""
    wall0 = time.perf_counter()
    sumo_config = config.sumo_config
    net_path = config.net_path
    if network is None:
        network = load_network(net_path)
    user_routes = [*(sumo_config.route_files if sumo_config else ()), *(Path(f) for f in config.route_files)]
    additional = [*(sumo_config.additional_files if sumo_config else ()), *(Path(f) for f in config.additional_files)]
    taken = find_vehicle(user_routes, config.take_over) if config.take_over is not None else None
    p = _plan_ego(config, network, taken)
    driver = MpcDriver(p.path, config.model, config.vehicle, config.mpc, config.actuator, p.lane_changes)
    if config.ego_share == 0:  # it steps alone: its per-step tables are set-up, before the loop
        driver.build_step_rows()
    track = plan_lane_track(p, network, driver.path_front_offset_m)
    profile = run_speed_profile(config, p, network, track)
    if config.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise SimulationError("--gui needs a display (DISPLAY is not set); run headless without --gui")
    if config.figures:  # imported now, not while writing (where a signal would cut the import short)
        import matplotlib.backends.backend_agg  # noqa: F401

        from ..control import plot as _control_plot  # noqa: F401
        from . import plot as _sim_plot  # noqa: F401
    out_dir = Path(config.out_dir)
    max_time = config.max_time_s if config.max_time_s is not None else 3.0 * profile.driving_time_s + 120.0
    created = _prepare_out_dir(out_dir)
    lock = DirLock(out_dir)
    stage: str | None = None
    sim = None
    try:
        try:
            lock.acquire()
        except OutputError as exc:
            raise SimulationError(str(exc)) from None
        _check_output_targets(out_dir)
        try:
            stage = tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}run-", dir=out_dir)
        except OSError as exc:
            raise SimulationError(f"cannot write into {out_dir}: {exc.strerror or exc}") from None
        routes = list(user_routes)
        if taken is not None:  # its route file without it
            write_without(taken.file, taken.veh_id, os.path.join(stage, DEMAND_FILE))
            routes[routes.index(taken.file)] = Path(stage) / DEMAND_FILE
        if config.traffic > 0:
            routes.append(background_traffic(net_path, stage, config.traffic, seed=config.seed,
                                             duration_s=config.traffic_duration_s, sumo_net=network.net))
        fleet_plan = None
        if config.ego_share > 0:
            fleet_plan = _plan_share(config, network, routes, taken, stage)
        step_length = config.step_length_s
        if step_length is None and sumo_config is None:
            step_length = config.mpc.sampling_period_s
        cmd = sumo_command(net_path, stage, step_length=step_length, seed=config.seed,
                           routes=routes, gui=config.gui, fcd=config.fcd,
                           lateral_resolution=config.lateral_resolution_m, extra=config.sumo_args,
                           config=sumo_config.file if sumo_config else None, additional=additional, trips=True)
        if received() is not None:  # a signal Python swallowed (one in an import's cleanup, say)
            raise received()
        wall_start = time.perf_counter()
        sim = start_sumo(cmd, backend=config.backend)
        wall_started = time.perf_counter()
        run = StartedRun(config, network, p, driver, track, profile, out_dir, sim, max_time, wall0,
                         wall_started - wall_start, wall_started, lock,
                         taken.depart_s if taken is not None else config.depart_s, taken, stage,
                         fleet_plan=fleet_plan)
    except BaseException:  # one cleanup for every failure before the run started
        if sim is not None:
            close_sumo(sim)
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        lock.release()
        _remove_folders(created)
        raise
    done: set[str] = set()
    try:  # the run has started: its files replace the earlier run's (SUMO keeps writing to them)
        try:
            _replace_outputs_of_earlier_runs(out_dir, stage, done)
            _write_json(out_dir / "plan.json", p.to_json_dict(network))
        except KeyboardInterrupt as exc:  # finish replacing them, then end the run at once (metrics.json says so)
            _replace_outputs_of_earlier_runs(out_dir, stage, done)
            _write_json(out_dir / "plan.json", p.to_json_dict(network))
            run.interrupt = exc
    except BaseException:
        close_sumo(sim)
        shutil.rmtree(stage, ignore_errors=True)
        run.release()
        raise
    return run


def _plan_share(config: RunConfig, network: RoadNetwork, routes: list, taken: DemandVehicle | None,
                stage: str) -> FleetPlan:
    """Choose and plan the ego share's vehicles (sim.mixed) and put into `routes`, in place of each
    route file that holds planned ones, a copy without them (in the staging folder)."""
    vehicles = choose(routes, config.ego_share, config.seed, exclude=[taken.veh_id] if taken else [])
    fleet_plan = plan_fleet(vehicles, lambda d: _plan_ego(config, network, d, depart_pos=None))
    by_file: dict = {}
    for d, _p in fleet_plan.planned:
        by_file.setdefault(d.file, set()).add(d.veh_id)
    for k, (file, ids) in enumerate(by_file.items()):
        out = Path(stage) / f"fleet-{k}-{Path(file).name}"
        write_without_many(file, ids, out)
        routes[routes.index(file)] = out
    return fleet_plan


_CONFIG_DEPART_POS = object()  # _plan_ego: the config's depart_pos_m


def _plan_ego(config: RunConfig, network: RoadNetwork, taken: DemandVehicle | None,
              depart_pos=_CONFIG_DEPART_POS) -> Plan:
    """The ego's plan: from origin to destination, or along the route of the vehicle it takes
    over (the shortest route between its ends when that route is a trip or cannot be planned).
    `depart_pos` (m, None: the planner's choice) overrides the config's depart_pos_m."""
    if depart_pos is _CONFIG_DEPART_POS:
        depart_pos = config.depart_pos_m
    if taken is None:
        return plan(network, config.origin, config.destination, config.planner, depart_pos=depart_pos)
    roads = {network.road(r).edge_id: r for r in network.graph.nodes}
    unknown = [e for e in (taken.edges[0], taken.edges[-1]) if e not in roads]
    if unknown:
        raise SimulationError(f"vehicle {taken.veh_id} to take over starts or ends on {unknown[0]}, "
                              "which is not a road the ego can drive")
    if taken.full and all(e in roads for e in taken.edges):
        names = [roads[e] for e in taken.edges]
        graph = network.graph
        if all(graph.has_edge(a, b) for a, b in zip(names, names[1:])):
            arcs = [graph[a][b] for a, b in zip(names, names[1:])]
            route = Route(tuple(names), tuple(a["direction"] for a in arcs), float(sum(a["weight"] for a in arcs)))
            try:
                return plan_route(network, route, config.planner, depart_pos=depart_pos)
            except CrossroadsError:
                pass  # its route has a turn the ego cannot plan: the planner's own choice below
    return plan(network, roads[taken.edges[0]], roads[taken.edges[-1]], config.planner, depart_pos=depart_pos)


def drive_run(run: StartedRun, progress: bool | None = None) -> DriveOutcome:
    """Step SUMO and the ego until it arrives or the time is up, then close SUMO. A SUMO error
    or Ctrl-C ends the loop and is reported in the outcome, not raised."""
    config, sim = run.config, run.sim
    bar = _Progress(run.plan.path.length, progress)
    out = run.outcome = DriveOutcome(ego=None, steps=0, sim_time_s=float("nan"), sumo_version="unknown",
                                     wall_loop_s=0.0)
    try:
        out.sumo_version = sumo_version(sim)
        errors = traci_errors(sim)
        if run.interrupt is None and received() is not None:  # a signal swallowed while the run started
            run.interrupt = received()
        if run.interrupt is not None:
            raise run.interrupt
        try:
            t = sim.simulation.getTime()
            fleet = out.fleet = _share_fleet(run, sim) if run.fleet_plan is not None else None
            if fleet is not None:
                fleet.add_due()
            if run.depart_s is not None:  # SUMO and the user's demand run on until the ego's time
                while t < run.depart_s - 1e-6:  # added at its time, SUMO inserts it in the next step
                    sim.simulationStep()
                    out.steps += 1
                    if fleet is not None:
                        fleet.step()
                    t = sim.simulation.getTime()
            out.ego = EgoVehicle(sim, EGO_ID, run.plan.edges, run.driver, body=config.vehicle,
                                 speed=SpeedParams(set_speed_mps=config.speed_mps),
                                 lane_track=run.lane_track, speed_profile=run.profile, ssm=True)
            driver = run.driver
            tracking = not config.gui  # with the gui: the path drawn, the view follows the ego once it is in
            if config.gui:
                show_path(sim, f"{EGO_ID}__path", run.plan.path)
            t0_ego = t
            t_end = t + run.max_time_s
            if fleet is not None:
                fleet.add(out.ego)
                t_end = max(t_end, _fleet_end_s(run))
            while t < t_end:
                sim.simulationStep()
                out.steps += 1
                if fleet is None:
                    if not out.ego.step():
                        break
                elif not fleet.step():
                    break
                if driver.controller.last_status == _OSQP_SIGINT:  # OSQP caught a Ctrl-C during its solve
                    raise interrupt()
                if not tracking and out.ego.departed:
                    track(sim, EGO_ID)
                    tracking = True
                t = sim.simulation.getTime()
                if not out.ego.arrived and out.ego.stuck is None:
                    bar.update(t, out.ego.state.s, out.ego.v)
                    if fleet is not None and t >= t0_ego + run.max_time_s:  # the main ego's own limit
                        fleet.end(out.ego)
        except errors as exc:
            raise SimulationError(f"SUMO error at t={_safe_time(sim):.2f} s: {exc}") from None
    except KeyboardInterrupt as exc:
        out.interrupted, out.interrupt = True, exc
    except SimulationError as exc:
        out.error = exc
    finally:
        try:
            resync(sim)  # a traci call cut short by the signal
            out.sim_time_s = _safe_time(sim)
        except KeyboardInterrupt as exc:  # the signal came just as the loop ended
            out.interrupted, out.interrupt = True, exc
        close_sumo(sim)  # a signal during it is delivered at its end at the latest
        bar.close()
        try:
            run.collect_late_outputs()
        except OutputError as exc:
            out.error = out.error or SimulationError(str(exc))
    out.wall_loop_s = time.perf_counter() - run.wall_started
    return out


def _share_fleet(run: StartedRun, sim) -> EgoFleet:
    """The fleet of a run with an ego share: its planned vehicles added at their depart times."""
    fleet = EgoFleet(sim)
    config, network = run.config, run.network
    for d, p in run.fleet_plan.planned:
        fleet.add_at(d.depart_s, d.veh_id,
                     lambda d=d, p=p: make_ego(sim, d, p, network, config, functools.partial(
                         run_speed_profile, config, set_speed_mps=config.share_set_speed_mps)))
    return fleet


def _fleet_end_s(run: StartedRun) -> float:
    """The run's end with an ego share: the last egos' departure plus 3x their path's length at
    the set speed and 120 s (the main ego's limit is its own), or the config's max time."""
    if run.config.max_time_s is not None:
        return -math.inf
    planned = run.fleet_plan.planned
    v = run.config.share_set_speed_mps
    return max((d.depart_s + 3.0 * p.path.length / v + 120.0 for d, p in planned), default=-math.inf)


def _fleet_rows(drive: DriveOutcome, rows: list[dict]) -> list[dict]:
    """egos.csv's rows: the share's egos (not the main one); `rows` SUMO's collision records."""
    counts: dict[str, int] = {}
    for c in rows:
        for who in {c.get("collider"), c.get("victim")}:
            counts[who] = counts.get(who, 0) + 1
    return [ego_row(e, counts.get(e.veh_id, 0) + len(unseen_contacts(e.body_contacts.contacts, rows, e.veh_id)))
            for e in drive.fleet.egos if e is not drive.ego]


def measure(run: StartedRun, drive: DriveOutcome) -> tuple[RunMetrics, dict | None]:
    """The run's metrics and the ego's trajectory columns (None when there was no ego)."""
    config, p, ego = run.config, run.plan, drive.ego
    model = vehicle_model(config.model, config.vehicle)
    cols = _trajectory_columns(ego, run.driver, p, model) if ego is not None else None
    total, involving, ego_rows = read_collisions(run.out_dir / COLLISION_FILE)
    # overlaps SUMO's collision check did not see (inside an unregulated junction) count as well
    unseen = unseen_contacts(ego.body_contacts.contacts, ego_rows) if ego is not None else []
    total, involving, ego_rows = total + len(unseen), involving + len(unseen), ego_rows + unseen
    tracking = {}
    if cols is not None and cols["t"].size:
        err = np.abs(cols["lateral_error"])
        tracking = dict(
            max_abs_lateral_error_m=float(err.max()),
            rms_lateral_error_m=float(np.sqrt(np.mean(err ** 2))),
            max_abs_kappa_driven=float(np.max(np.abs(cols["kappa"]))),
            max_lateral_accel_mps2=lateral_accel(cols),
            ego_time_s=float(cols["t"][-1] - cols["t"][0]),
            ego_distance_m=float(np.sum(np.hypot(np.diff(cols["x"]), np.diff(cols["y"])))),
            ego_progress_m=float(cols["s"][-1]),
            ego_stopped_time_s=float(np.count_nonzero(np.abs(cols["v"]) < 0.05) * ego.dt),
        )
    if ego is not None:
        tracking.update(
            step_length_s=ego.dt,
            controller_period_s=run.driver.sampling_period_s,
            controller_periods_per_step=run.driver.periods_per_step,
            max_steering_rate_rad_s=run.driver.max_steering_rate_rad_s,
            insertion_delay_s=float(ego.insertion_delay_s) if ego.departed else None,
            stopped_time_by_reason_s={k: round(v, 3) for k, v in sorted(ego.stopped_s.items())},
            stop_foes={k: sorted(v) for k, v in sorted(ego.stop_foes.items())},
            stuck=ego.stuck,
        )
    if drive.fleet is not None:
        rows = read_collision_rows(run.out_dir / COLLISION_FILE)
        run.fleet_rows = _fleet_rows(drive, rows)
        ids = {e.veh_id for e in drive.fleet.egos} | {EGO_ID}
        any_ego = sum(1 for c in rows if c.get("collider") in ids or c.get("victim") in ids) + sum(
            len(unseen_contacts(e.body_contacts.contacts, rows, e.veh_id)) for e in drive.fleet.egos)
        tracking["fleet"] = fleet_totals(run.fleet_rows, run.fleet_plan, drive.fleet.refused, any_ego,
                                         tracking.get("max_abs_lateral_error_m"))
    metrics = RunMetrics(
        reached_destination=bool(ego is not None and ego.arrived),
        interrupted=drive.interrupted,
        error=None if drive.error is None else str(drive.error),
        origin=p.route.roads[0],
        destination=p.route.roads[-1],
        route=list(p.route.roads),
        path_length_m=p.path.length,
        steps=drive.steps,
        sim_time_s=drive.sim_time_s,
        sumo_version=drive.sumo_version,
        wall_time_s=time.perf_counter() - run.wall0,
        wall_time_sumo_start_s=run.wall_sumo_start_s,
        wall_time_loop_s=drive.wall_loop_s,
        collisions_total=total,
        collisions_ego=involving,
        ego_collisions=ego_rows,
        failed_solves=run.driver.failed_solves,
        parameters=config.to_json_dict(),
        **read_ssm(run.out_dir / SSM_FILE),
        sumo_teleports=read_teleports(run.out_dir / STATISTICS_FILE),
        **tracking,
    )
    return metrics, cols


def write_outputs(run: StartedRun, metrics: RunMetrics, cols: dict | None, figures: bool = True) -> RunMetrics:
    """Check that SUMO's outputs are complete, write trajectory.csv, the figures (if the config
    asks and `figures`) and metrics.json; returns the metrics with the figures and the list of
    output files filled in. A failed write is an OutputError naming the file."""
    if not run.out_dir.is_dir():
        raise OutputError(f"the run directory {run.out_dir} vanished during the run")
    _check_sumo_output(run.out_dir / COLLISION_FILE, "</collisions>")
    if run.config.fcd != "none":
        _check_sumo_output(run.out_dir / FCD_FILE, "</fcd-export>")
    _check_sumo_output(run.out_dir / TRIPINFO_FILE, "</tripinfos>")
    if (run.out_dir / SSM_FILE).exists():
        _check_sumo_output(run.out_dir / SSM_FILE, "</SSMLog>")
    if run.fleet_rows is not None:
        write_egos_csv(run.out_dir / EGOS_FILE, run.fleet_rows)
    if cols is not None and cols["t"].size:
        _write_trajectory(run.out_dir / "trajectory.csv", cols)
        if run.config.figures and figures:
            metrics = replace(metrics, figures=_write_figures(run.out_dir, cols, run.plan, run.network))
    metrics = replace(metrics, outputs=sorted(f.name for f in run.out_dir.iterdir()
                                              if f.is_file() and not f.name.startswith(".sumo-crossroads")))
    _write_json(run.out_dir / "metrics.json", metrics.to_json_dict())
    return metrics


def _safe_time(sim) -> float:
    try:
        return float(sim.simulation.getTime())
    except Exception:  # noqa: BLE001 - SUMO may already be gone
        return float("nan")

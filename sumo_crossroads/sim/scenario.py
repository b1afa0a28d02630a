"""One co-simulation run, end to end: plan the route and path on a network, start SUMO with
(optional) seeded background traffic, drive the MPC ego via moveToXY until it arrives, and record
everything into a run directory (metrics.json, trajectory.csv, plan.json, fcd.xml,
collisions.xml, the background route file and the figures). The `run` and `demo` commands call
`run_scenario`; so can a user."""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..control import MODELS, ActuatorParams, MpcParams, VehicleParams, vehicle_model
from ..errors import CrossroadsError, SimulationError
from ..network import RoadNetwork, fig1_net_path, load_network
from ..planning import Plan, PlannerParams, plan
from .driver import MpcDriver
from .ego import EgoVehicle
from .lanes_along import plan_lane_track
from .safety import SpeedParams
from .sumo import COLLISION_FILE, close_sumo, start_sumo, sumo_command, traci_errors
from .traffic import background_traffic

EGO_ID = "ego"
TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "phi", "v", "s", "x_ref", "y_ref", "theta_ref",
                      "kappa_ref", "lateral_error")


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on. `net` None is the bundled Fig. 1 network; `max_time_s` None
    allows 3x the time the path takes at the set speed plus 120 s."""

    origin: str = "r11"
    destination: str = "r15"
    net: str | None = None
    out_dir: str = "runs/r11-r15"
    traffic: int = 0
    traffic_duration_s: float = 100.0
    seed: int = 42
    speed_mps: float = 3.0
    model: str = "paper"
    backend: str = "libsumo"
    gui: bool = False
    max_time_s: float | None = None
    fcd: str = "ego"
    lateral_resolution_m: float | None = 0.8
    sumo_args: tuple[str, ...] = ()
    figures: bool = True
    planner: PlannerParams = field(default_factory=PlannerParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    actuator: ActuatorParams | None = None

    def __post_init__(self) -> None:
        if isinstance(self.traffic, bool) or not isinstance(self.traffic, int) or self.traffic < 0:
            raise ValueError(f"traffic must be a whole number of vehicles >= 0, got {self.traffic!r}")
        if not (isinstance(self.speed_mps, (int, float)) and math.isfinite(self.speed_mps) and self.speed_mps > 0):
            raise ValueError(f"speed must be a positive number of m/s, got {self.speed_mps!r}")
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.backend not in ("libsumo", "traci"):
            raise ValueError(f"backend must be 'libsumo' or 'traci', got {self.backend!r}")
        if self.gui and self.backend != "traci":
            raise ValueError("sumo-gui runs over a traci socket: use backend='traci' with gui=True")
        if self.max_time_s is not None and not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"max time must be a positive number of seconds, got {self.max_time_s!r}")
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
    def net_path(self) -> Path:
        return Path(self.net) if self.net is not None else Path(fig1_net_path())


@dataclass(frozen=True)
class RunResult:
    """The run's metrics (as written to metrics.json), its trajectory columns and its plan."""

    metrics: dict
    trajectory: dict
    plan: Plan
    out_dir: Path


def lane_changes_of(p: Plan) -> tuple[tuple[float, float, int], ...]:
    """(s_start, s_end, side) of each lane change of the plan, side +1 left, -1 right (SUMO lane
    indices grow to the left)."""
    return tuple((m.s_start, m.s_end, 1 if m.to_lane > m.from_lane else -1)
                 for m in p.maneuvers if m.kind == "lane_change")


def _prepare_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimulationError(f"cannot create output directory {out_dir}: {exc.strerror or exc}") from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise SimulationError(f"output directory {out_dir} is not writable")


def _write_json(file: Path, data) -> None:
    tmp = file.with_suffix(file.suffix + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1)
        fh.write("\n")
    os.replace(tmp, file)


# What a run writes into its directory: removed first, so that no file of an earlier run in the
# same directory passes for this run's.
RUN_OUTPUTS = ("metrics.json", "trajectory.csv", "plan.json", "fcd.xml", "collisions.xml", "sumo.log",
               "background.rou.xml", "fig11_paths.png", "fig12_lateral_error.png", "fig13_heading.png",
               "fig14_curvature.png", "map_driven.png")


def _remove_outputs_of_earlier_runs(out_dir: Path) -> None:
    for name in RUN_OUTPUTS:
        (out_dir / name).unlink(missing_ok=True)


def read_collisions(file: Path, ego_id: str = EGO_ID) -> tuple[int, int, list[dict]]:
    """(total, involving the ego, the ego's collision records) from SUMO's collision-output."""
    if not file.exists() or file.stat().st_size == 0:
        return 0, 0, []
    try:
        root = ET.parse(file).getroot()
    except ET.ParseError:  # a run cut short leaves the file unterminated
        text = file.read_text(errors="replace")
        root = ET.fromstring(text if text.rstrip().endswith("</collisions>") else text + "</collisions>")
    rows = [c.attrib for c in root.iter("collision")]
    ego_rows = [r for r in rows if ego_id in (r.get("collider"), r.get("victim"))]
    return len(rows), len(ego_rows), ego_rows


def _trajectory_columns(ego: EgoVehicle, driver: MpcDriver, p: Plan, model) -> dict:
    tr = ego.trajectory()
    x_ref, y_ref, theta_ref, _phi_ref, kappa_ref, _psi = driver.controller.reference.at(tr["s"])
    if tr["s"].size:
        _s, offset = p.path.project(np.column_stack([tr["x"], tr["y"]]), s_hint=tr["s"])
    else:
        offset = np.zeros(0)
    cols = {"t": tr["t"], "x": tr["x"], "y": tr["y"], "theta": tr["theta"], "phi": tr["phi"],
            "v": tr["v"], "s": tr["s"], "x_ref": x_ref, "y_ref": y_ref, "theta_ref": theta_ref,
            "kappa_ref": kappa_ref, "lateral_error": np.asarray(offset, dtype=float)}
    cols["kappa"] = np.asarray(model.curvature(tr["phi"]), dtype=float)
    return cols


def _write_trajectory(file: Path, cols: dict) -> None:
    tmp = file.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJECTORY_COLUMNS)
        w.writerows(np.column_stack([cols[c] for c in TRAJECTORY_COLUMNS]).round(6).tolist())
    os.replace(tmp, file)


def _write_figures(out_dir: Path, cols: dict, p: Plan, network: RoadNetwork) -> list[str]:
    from ..control.plot import write_tracking_figures
    from .plot import plot_driven

    _s, px, py, _th, _k = p.path.sample(0.5)
    files = write_tracking_figures(
        out_dir, s=cols["s"], x=cols["x"], y=cols["y"], theta=cols["theta"], theta_ref=cols["theta_ref"],
        kappa=cols["kappa"], kappa_ref=cols["kappa_ref"], lateral_error=cols["lateral_error"],
        path_x=px, path_y=py)
    map_file = out_dir / "map_driven.png"
    plot_driven(network, p, cols["x"], cols["y"], map_file)
    return [os.path.basename(f) for f in files] + [map_file.name]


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
    """Run one scenario (see the module doc). Bad input raises a CrossroadsError or ValueError
    before anything is written; a SUMO error mid-run raises SimulationError naming the simulation
    time, after the outputs so far are written. Ctrl-C closes SUMO and keeps what was written
    (metrics.json then says "interrupted": true) before re-raising KeyboardInterrupt."""
    wall0 = time.perf_counter()
    net_path = config.net_path
    if network is None:
        network = load_network(net_path)
    p = plan(network, config.origin, config.destination, config.planner)
    driver = MpcDriver(p.path, config.model, config.vehicle, config.mpc, config.actuator, lane_changes_of(p))
    model = vehicle_model(config.model, config.vehicle)
    if config.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise SimulationError("--gui needs a display (DISPLAY is not set); run headless without --gui")
    out_dir = Path(config.out_dir)
    _prepare_out_dir(out_dir)
    _remove_outputs_of_earlier_runs(out_dir)

    routes = []
    if config.traffic > 0:
        routes.append(background_traffic(net_path, out_dir, config.traffic, seed=config.seed,
                                         duration_s=config.traffic_duration_s, sumo_net=network.net))
    cmd = sumo_command(net_path, out_dir, step_length=config.mpc.sampling_period_s, seed=config.seed,
                       routes=routes, gui=config.gui, fcd=config.fcd,
                       lateral_resolution=config.lateral_resolution_m, extra=config.sumo_args)
    max_time = config.max_time_s if config.max_time_s is not None else 3.0 * p.path.length / config.speed_mps + 120.0
    wall_start = time.perf_counter()
    try:
        sim = start_sumo(cmd, backend=config.backend)
    except SimulationError:
        _remove_outputs_of_earlier_runs(out_dir)  # nothing of a run that never started
        raise
    wall_started = time.perf_counter()
    _write_json(out_dir / "plan.json", p.to_json_dict(network))
    bar = _Progress(p.path.length, progress)
    interrupted = False
    error: CrossroadsError | None = None
    steps = 0
    ego: EgoVehicle | None = None
    version = sumo_version(sim)
    try:
        ego = EgoVehicle(sim, EGO_ID, p.edges, driver, body=config.vehicle,
                         speed=SpeedParams(set_speed_mps=config.speed_mps), lane_track=plan_lane_track(p, network, config.vehicle))
        errors = traci_errors(sim)
        try:
            t = sim.simulation.getTime()
            while t < max_time:
                sim.simulationStep()
                steps += 1
                if not ego.step():
                    break
                t = sim.simulation.getTime()
                bar.update(t, ego.state.s, ego.v)
        except errors as exc:
            raise SimulationError(f"SUMO error at t={_safe_time(sim):.2f} s: {exc}") from None
    except KeyboardInterrupt:
        interrupted = True
    except SimulationError as exc:
        error = exc
    finally:
        sim_time = _safe_time(sim)
        close_sumo(sim)
        bar.close()
    wall_loop = time.perf_counter() - wall_started

    cols = _trajectory_columns(ego, driver, p, model) if ego is not None else None
    total, involving, ego_rows = read_collisions(out_dir / COLLISION_FILE)
    metrics = {
        "reached_destination": bool(ego is not None and ego.arrived),
        "interrupted": interrupted,
        "error": None if error is None else str(error),
        "origin": config.origin,
        "destination": config.destination,
        "route": list(p.route.roads),
        "path_length_m": p.path.length,
        "steps": steps,
        "sim_time_s": sim_time,
        "sumo_version": version,
        "wall_time_s": time.perf_counter() - wall0,
        "wall_time_sumo_start_s": wall_started - wall_start,
        "wall_time_loop_s": wall_loop,
        "collisions_total": total,
        "collisions_ego": involving,
        "ego_collisions": ego_rows,
        "failed_solves": driver.controller.failed_solves,
        "parameters": config.to_json_dict(),
    }
    if cols is not None and cols["t"].size:
        err = np.abs(cols["lateral_error"])
        metrics.update({
            "max_abs_lateral_error_m": float(err.max()),
            "rms_lateral_error_m": float(np.sqrt(np.mean(err ** 2))),
            "max_abs_kappa_driven": float(np.max(np.abs(cols["kappa"]))),
            "ego_time_s": float(cols["t"][-1] - cols["t"][0]),
            "ego_distance_m": float(np.sum(np.hypot(np.diff(cols["x"]), np.diff(cols["y"])))),
            "ego_progress_m": float(cols["s"][-1]),
            "ego_stopped_time_s": float(np.count_nonzero(cols["v"] < 0.05) * config.mpc.sampling_period_s),
        })
        _write_trajectory(out_dir / "trajectory.csv", cols)
        if config.figures:
            metrics["figures"] = _write_figures(out_dir, cols, p, network)
    metrics["outputs"] = sorted(f.name for f in out_dir.iterdir() if f.is_file())
    _write_json(out_dir / "metrics.json", metrics)
    if interrupted:
        raise KeyboardInterrupt
    if error is not None:
        raise error
    return RunResult(metrics, cols or {}, p, out_dir)


def _safe_time(sim) -> float:
    try:
        return float(sim.simulation.getTime())
    except Exception:  # noqa: BLE001 - SUMO may already be gone
        return float("nan")

"""Every benchmark of the project in one command: routing, geometry, planning, control and the
co-simulation (tools/bench_<stage>.py), printed as one table against the targets of the issues.

    python tools/bench.py [--quick] [--json FILE]

Each figure is the median over repeated runs of its stage benchmark (each run timing many calls
after warming its caches; the co-simulation after one untimed SUMO run), with the range of the
repeats as its spread. The 60 x 60 grid of the routing and planning figures is built once into
$XDG_CACHE_HOME/sumo-crossroads/bench/ (default ~/.cache/...) and reused. With --json, the plots
(co-simulation cost against background traffic, controller step-time distribution) are written
next to the JSON file as <name>_cosim.png and <name>_controller.png.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_control  # noqa: E402
import bench_fleet  # noqa: E402
import bench_geometry  # noqa: E402
import bench_planning  # noqa: E402
import bench_routing  # noqa: E402
import bench_sim  # noqa: E402
import bench_sweep  # noqa: E402
from sumo_crossroads.control import r11_r15_like_path, track  # noqa: E402
from sumo_crossroads.network import build_network, grid_spec, load_network, shortest_route  # noqa: E402
from sumo_crossroads.network.build import netconvert_version, plain_xml  # noqa: E402

GRID_SIZE = 60
COSIM_TARGET_VEHICLES = "200"

# key: (label, unit, target as (comparison, value) or None, what it compares against)
ROWS = {
    "route_query_ms": ("route query, 60x60 grid", "ms", ("<=", 10.0),
                       "Dijkstra between random roads of the 60x60 one-way grid, network loaded"),
    "turn_solve_us": ("turn() 90 deg, xc 5 m", "us", ("<=", 100.0),
                      "one continuous-curvature turn path (half-turn solve + path)"),
    "half_turn_solve_us": ("half-turn solve 45 deg", "us", None, "solve_half_turn alone"),
    "path_sample_ms": ("sample 500 m path at 0.01 m", "ms", ("<=", 10.0),
                       "route-like path: straights, 2 turns, 2 lane changes"),
    "clothoid_sample_ms": ("sample 500 m all-clothoid path", "ms", None,
                           "worst case: back-to-back lane changes"),
    "project_hint_us": ("project 1 point with hint", "us", ("<=", 20.0), "the MPC's per-step call"),
    "plan_r11_r15_ms": ("plan r11 -> r15 (Fig. 1)", "ms", ("<=", 5.0),
                        "plan(): route + lane plan + path + corridor check"),
    "plan_grid60_ms": ("plan random route, 60x60 grid", "ms", ("<=", 50.0),
                       "plan() between random roads, corridor check on"),
    "controller_step_us": ("MPC controller step", "us", ("<=", 40.0),
                           "one step (linearise, condense, OSQP solve), r11->r15-shaped path"),
    "cvxpy_step_us": ("same QP in cvxpy (OSQP)", "us", None, "the baseline for the speed-up"),
    "controller_speedup_vs_cvxpy": ("controller speed-up vs cvxpy", "x", (">=", 30.0),
                                    "cvxpy step / our step (medians)"),
    "scenario_no_traffic_wall_s": ("r11 -> r15 run, no traffic", "s", ("<=", 1.0),
                                   "run_scenario loop wall time, SUMO start-up excluded"),
    "scenario_sumo_start_s": ("SUMO start-up", "s", None, "excluded from the line above"),
    "scenario_steps": ("r11 -> r15 steps", "", None, "simulation steps of 0.05 s"),
    "fleet_step_us_per_ego_1": ("fleet step per ego, 1 ego", "us", None,
                                "tools/bench_fleet.py: EgoFleet.step per ego and step, SUMO's step excluded; the single ego"),
    "fleet_step_us_per_ego_10": ("fleet step per ego, 10 egos", "us", None, "10 egos starting at once at seeded places"),
    "fleet_step_us_per_ego_100": ("fleet step per ego, 100 egos", "us", None, "100 egos starting at once (dense traffic)"),
    "fleet_step_us_per_ego_1_among_100": ("fleet step per ego, 1 ego among 99", "us", None,
                                          "the single ego in the same traffic: 99 SUMO-driven vehicles at the other places"),
    "fleet_batch_ratio_100": ("fleet per-ego cost, 100 egos / 1 ego", "x", ("<=", 0.4),
                              "fleet_step_us_per_ego 100 over 1 (per pair of runs)"),
    "fleet_batch_ratio_100_same_traffic": ("the same over 1 ego among 99", "x", None,
                                           "fleet_step_us_per_ego 100 over 1 among 99 (per pair of runs)"),
    "fleet_batch_ratio_100_cpu": ("the same in CPU time", "x", None,
                                  "thread CPU time instead of wall time (robust to other load on the machine)"),
    "fleet_overhead_10pct_1000_same_speed_cpu": ("the same against the egos' vehicles at 3 m/s", "x", None,
                                                 "CPU time; the SUMO-driven run with the egos' vehicles capped at the "
                                                 "egos' set speed (the same traffic): the fleet's own cost"),
    "fleet_overhead_10pct_1000_cpu": ("mixed traffic overhead in CPU time", "x", None,
                                      "process CPU time over both loops (libsumo in-process; planning before the loop excluded)"),
    "fleet_overhead_10pct_1000": ("mixed traffic overhead, 10% egos", "x", ("<=", 1.3),
                                  "loop wall time, 1000 background vehicles over 500 s on an 8x8 grid (--quick: 100 "
                                  "over 60 s), 10% MPC egos at 3 m/s, over the same steps all SUMO-driven (the same "
                                  "fcd-output)"),
    "fleet_overhead_10pct_1000_traffic_speed": ("the same, egos at the traffic's speed", "x", None,
                                                "loop wall time; the share's egos at 13.89 m/s (--share-speed), "
                                                "the grid's limit, as the vehicles they took over"),
    "fleet_overhead_placement_floor": ("mixed traffic overhead, placement alone", "x", None,
                                       "the same demand, 10% of the vehicles moved by moveToXY and setSpeed to where "
                                       "SUMO drove them (a fleet whose control costs nothing) over all SUMO-driven"),
    "sweep_runs_per_min_1w": ("sweep throughput, 1 worker", "runs/min", None,
                              "tools/bench_sweep.py: 12 Fig. 1 runs at 3 m/s, 0-50 background vehicles (--quick: 4, 0-20)"),
    "sweep_runs_per_min_2w": ("sweep throughput, 2 workers", "runs/min", None, "the same sweep"),
    "sweep_speedup_2w": ("sweep speed-up, 2 workers vs 1", "x", (">=", 1.7),
                         "runs/min ratio; needs 2 free cores (see the load average)"),
    "sweep_concurrency_2w": ("sweep runs in flight, 2 workers", "", None,
                             "sum of run wall times / sweep wall time: 2 = the pool never idles"),
    "sweep_overhead_fraction": ("sweep overhead per run", "", ("<=", 0.05),
                                "(sweep wall - time in run_scenario) / runs, over the mean time in run_scenario"),
    "sweep_dask_vs_pool": ("sweep on Dask (127.0.0.1) vs pool", "x", ("<=", 1.1),
                           "wall time ratio, 2 workers each, 3 pairs of sweeps alternated (not measured with --quick)"),
}


def _stat(values) -> dict:
    values = [float(v) for v in values]
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


# ---- machine -----------------------------------------------------------------------------------

def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import libsumo

        sumo = str(libsumo.getVersion()[1])
    except Exception:  # noqa: BLE001 - informative only
        sumo = "unknown"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent,
                                capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.TimeoutExpired):
        commit = None
    return {
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "python": platform.python_version(),
        "sumo": sumo,
        "numpy": np.__version__,
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
        "git_commit": commit,
    }


# ---- cached grid -------------------------------------------------------------------------------

def cached_grid(size: int = GRID_SIZE) -> tuple[Path, bool]:
    """The size x size grid's .net.xml under the cache, built there once (keyed by its sources and
    netconvert's version); returns (path, built now)."""
    spec = grid_spec(size, size)
    digest = hashlib.sha1(netconvert_version().encode())
    for name, text in sorted(plain_xml(spec).items()):
        digest.update(name.encode() + b"\0" + text.encode())
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = root / "sumo-crossroads" / "bench" / f"grid{size}x{size}-{digest.hexdigest()[:12]}"
    net = folder / f"{spec.name}.net.xml"
    if net.is_file():
        return net, False
    return build_network(spec, folder), True


# ---- stages ------------------------------------------------------------------------------------

def bench_grid_stages(quick: bool, repeats: int, log) -> dict:
    net_file, built = cached_grid()
    log(f"{GRID_SIZE}x{GRID_SIZE} grid: {'built into' if built else 'cached at'} {net_file}")
    t0 = time.perf_counter()
    network = load_network(net_file)
    load_s = time.perf_counter() - t0
    roads = sorted(network.roads)
    shortest_route(network, roads[0], roads[-1])  # builds the cached CSR graph
    routing, planning = [], []
    for k in range(repeats):
        log(f"routing + planning, run {k + 1}/{repeats}")
        routing.append(bench_routing.run(quick, network=network, size=GRID_SIZE))
        planning.append(bench_planning.run(quick, network=network, size=GRID_SIZE))
    return {"grid_file": str(net_file), "grid_load_s": load_s, "routing": routing, "planning": planning}


def bench_controller(quick: bool, repeats: int, log) -> dict:
    """bench_control's measurement on the paper's model: `repeats` replays of the closed loop
    (per-step times kept for the distribution) and the cvxpy baseline, when cvxpy is importable."""
    path = r11_r15_like_path()
    result = track(path, speed=3.0, model="paper")
    try:
        import cvxpy  # noqa: F401

        has_cvxpy = True
    except ImportError:
        has_cvxpy = False
    ours, cvx, speedup, all_us, cvx_all = [], [], [], [], []
    for k in range(repeats):
        log(f"controller, run {k + 1}/{repeats}")
        us, ctl = bench_control._replay_times(path, result, "paper", passes=1)
        ours.append(float(np.median(us)))
        all_us.append(us)
        if has_cvxpy:
            cv_us, diff = bench_control._cvxpy_times(ctl, result, stride=60 if quick else 10)
            cvx.append(float(np.median(cv_us)))
            speedup.append(cvx[-1] / ours[-1])
            cvx_all.append(cv_us)
    us = np.concatenate(all_us)
    return {"step_us": ours, "cvxpy_us": cvx, "speedup": speedup, "has_cvxpy": has_cvxpy,
            "step_samples_us": us, "cvxpy_samples_us": np.concatenate(cvx_all) if cvx_all else np.zeros(0),
            "step_p90_us": float(np.percentile(us, 90)), "step_p99_us": float(np.percentile(us, 99)),
            "steps_per_run": int(result.t.size)}


def gather(quick: bool, log=lambda msg: None) -> tuple[dict, dict]:
    """All figures: (the JSON object, raw arrays for the plots)."""
    repeats = 3 if quick else 5
    t_start = time.perf_counter()
    out: dict = {"mode": "quick" if quick else "full", "machine": machine_info(), "notes": []}
    spread: dict = {}

    sections = {}

    def timed(name, fn, *args):
        t0 = time.perf_counter()
        result = fn(*args)
        sections[name] = round(time.perf_counter() - t0, 2)
        return result

    grid = timed("routing_planning", bench_grid_stages, quick, repeats, log)
    geo = timed("geometry", lambda: [bench_geometry.run(quick) for _ in range(repeats + 1)][1:])  # first: warm-up
    ctl = timed("control", bench_controller, quick, repeats, log)
    log("co-simulation (SUMO)")
    sim = timed("cosim", bench_sim.run, quick)
    log("mixed traffic (EgoFleet)")
    flt = timed("fleet", bench_fleet.run, quick, None, log)
    log("sweep (process pool, Dask)")
    swp = timed("sweep", bench_sweep.run, quick, log, not quick)

    figures = {
        "route_query_ms": [r["median_query_ms"] for r in grid["routing"]],
        "turn_solve_us": [g["turn_path_us"] for g in geo],
        "half_turn_solve_us": [g["half_turn_solve_us"] for g in geo],
        "path_sample_ms": [g["route_sample_0.01m_ms"] for g in geo],
        "clothoid_sample_ms": [g["clothoid_sample_0.01m_ms"] for g in geo],
        "project_hint_us": [g["project_one_hint_us"] for g in geo],
        "plan_r11_r15_ms": [p["fig1_r11_r15_median_ms"] for p in grid["planning"]],
        "plan_grid60_ms": [p["grid_median_ms"] for p in grid["planning"]],
        "controller_step_us": ctl["step_us"],
        "cvxpy_step_us": ctl["cvxpy_us"] or None,
        "controller_speedup_vs_cvxpy": ctl["speedup"] or None,
        "scenario_no_traffic_wall_s": sim["cosim"]["0"]["ego_loop_s"],
        "scenario_sumo_start_s": sim["cosim"]["0"]["sumo_start_s"],
        "scenario_steps": sim["cosim"]["0"]["steps"],
        "fleet_step_us_per_ego_1": [r["us_per_ego_step"] for r in flt["fleet_step"]["1"]],
        "fleet_step_us_per_ego_10": [r["us_per_ego_step"] for r in flt["fleet_step"]["10"]],
        "fleet_step_us_per_ego_100": [r["us_per_ego_step"] for r in flt["fleet_step"]["100"]],
        "fleet_step_us_per_ego_1_among_100": [r["us_per_ego_step"] for r in flt["fleet_step"]["1_among_100"]],
        "fleet_batch_ratio_100": [a["us_per_ego_step"] / b["us_per_ego_step"]
                                  for a, b in zip(flt["fleet_step"]["100"], flt["fleet_step"]["1"])],
        "fleet_batch_ratio_100_same_traffic": [a["us_per_ego_step"] / b["us_per_ego_step"] for a, b in
                                               zip(flt["fleet_step"]["100"], flt["fleet_step"]["1_among_100"])],
        "fleet_batch_ratio_100_cpu": [a["cpu_us_per_ego_step"] / b["cpu_us_per_ego_step"]
                                      for a, b in zip(flt["fleet_step"]["100"], flt["fleet_step"]["1"])],
        "fleet_overhead_10pct_1000": [r["ratio"] for r in flt["overhead"]],
        "fleet_overhead_10pct_1000_cpu": [r["cpu_ratio"] for r in flt["overhead"]],
        "fleet_overhead_10pct_1000_same_speed_cpu": [r["same_speed_cpu_ratio"] for r in flt["overhead"]],
        "fleet_overhead_10pct_1000_traffic_speed": [r["ratio"] for r in flt["overhead_traffic_speed"]],
        "fleet_overhead_placement_floor": [r["ratio"] for r in flt["placement_floor"]],
        "sweep_runs_per_min_1w": [swp["runs_per_min_1_worker"]],
        "sweep_runs_per_min_2w": [swp["runs_per_min_2_workers"]],
        "sweep_speedup_2w": [swp["speedup_2_workers"]],
        "sweep_concurrency_2w": [swp["concurrency_2_workers"]],
        "sweep_overhead_fraction": [swp["overhead_fraction"]],
        "sweep_dask_vs_pool": swp["dask_vs_pool_pairs"],  # None with --quick
    }
    for key, values in figures.items():
        if values is None:
            out[key] = None
            continue
        spread[key] = _stat(values)
        out[key] = spread[key]["median"]
    out["scenario_steps"] = int(out["scenario_steps"])
    out["sweep"] = swp
    out["fleet_step_us_per_ego"] = {n: statistics.median(r["us_per_ego_step"] for r in runs)
                                    for n, runs in flt["fleet_step"].items()}
    out["fleet"] = {"per_ego": flt["fleet_step"], "overhead": flt["overhead"],
                    "overhead_traffic_speed": flt["overhead_traffic_speed"], "placement_floor": flt["placement_floor"],
                    "steps": flt["steps"],
                    "overhead_vehicles": flt["overhead_vehicles"], "overhead_duration_s": flt["overhead_duration_s"]}
    if quick:
        out["notes"].append(f"quick: fleet_overhead_10pct_1000 measured with {flt['overhead_vehicles']} background "
                            f"vehicles over {flt['overhead_duration_s']:.0f} s (one pair), not 1000")
    out["notes"] += [f"sweep: {n}" for n in swp.get("notes", [])]
    if not ctl["has_cvxpy"]:
        out["notes"].append("cvxpy is not importable: cvxpy_step_us and controller_speedup_vs_cvxpy are null "
                            "(install the bench extra: pip install -e \".[bench]\")")
    cosim = sim["cosim"]
    out["cosim_overhead"] = {n: statistics.median(c["ratio"]) for n, c in cosim.items()}
    spread["cosim_overhead"] = {n: _stat(c["ratio"]) for n, c in cosim.items()}
    out["cosim_runs"] = {n: {"ego_loop_s": _stat(c["ego_loop_s"]), "sumo_driven_loop_s": _stat(c["sumo_driven_loop_s"]),
                             "steps": c["steps"], "ego_reached": c["ego_reached"],
                             "ego_overhead_us_per_step": 1e6 * statistics.median(
                                 (e - r) / s for e, r, s in zip(c["ego_loop_s"], c["sumo_driven_loop_s"], c["steps"])),
                             "max_collisions": c["max_collisions"]} for n, c in cosim.items()}
    out["spread"] = spread
    out["controller_step_p90_us"] = ctl["step_p90_us"]
    out["controller_step_p99_us"] = ctl["step_p99_us"]
    out["grid"] = {"size": f"{GRID_SIZE}x{GRID_SIZE}", "file": grid["grid_file"], "load_s": grid["grid_load_s"],
                   "roads": grid["routing"][0]["roads"], "arcs": grid["routing"][0]["arcs"],
                   "queries_per_run": grid["routing"][0]["queries"], "routes_per_run": grid["planning"][0]["grid_routes"]}
    out["targets"] = targets(out)
    out["stages"] = {"routing": grid["routing"], "planning": grid["planning"], "geometry": geo}
    out["repeats"] = repeats
    out["section_s"] = sections
    out["elapsed_s"] = time.perf_counter() - t_start
    if quick:
        out["notes"].append("quick: fewer calls per run, 3 runs per figure; co-simulation with 0 (3 pairs) and 200 "
                            "background vehicles (one ego / SUMO-driven pair: noisy, quote the full run)")
    raw = {"step_us": ctl["step_samples_us"], "cvxpy_us": ctl["cvxpy_samples_us"], "cosim": cosim}
    return out, raw


def targets(out: dict) -> dict:
    result = {}
    for key, (_label, _unit, target, _against) in ROWS.items():
        if target is not None:
            result[key] = _check(out.get(key), *target)
    result[f"cosim_overhead[{COSIM_TARGET_VEHICLES}]"] = _check(out["cosim_overhead"].get(COSIM_TARGET_VEHICLES), "<=", 1.2)
    return result


def _check(value, op: str, target: float) -> dict:
    met = None if value is None else (value <= target if op == "<=" else value >= target)
    return {"target": f"{op} {target:g}", "met": met}


# ---- output ------------------------------------------------------------------------------------

def _fmt(v: float | None) -> str:
    if v is None:
        return "n/a"
    a = abs(v)
    return f"{v:.0f}" if a >= 100 else f"{v:.1f}" if a >= 10 else f"{v:.2f}" if a >= 1 else f"{v:.3f}"


def table(out: dict, command: str) -> str:
    m = out["machine"]
    lines = [f"Machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, {m['sumo']}; {m['date']}; "
             f"load average at start {m['load_average_at_start'][0]}",
             f"Command: {command}  ({out['mode']}, median of {out['repeats']} runs, spread = min-max of the runs)",
             "",
             "| figure | median | spread | target | met | compares against |",
             "| --- | --- | --- | --- | --- | --- |"]
    for key, (label, unit, target, against) in ROWS.items():
        value, s = out.get(key), out["spread"].get(key)
        rng = f"{_fmt(s['min'])}-{_fmt(s['max'])}" if s and s["n"] > 1 else "n=1" if s else ""
        tgt = out["targets"].get(key, {})
        met = {True: "yes", False: "NO", None: "n/a"}[tgt.get("met")] if tgt else ""
        lines.append(f"| {label} | {_fmt(value)}{'' if value is None else ' ' + unit} | {rng} | "
                     f"{tgt.get('target', '')} {unit if tgt else ''} "
                     f"| {met} | {against} |".replace("  ", " "))
    for n, ratio in out["cosim_overhead"].items():
        s = out["spread"]["cosim_overhead"][n]
        r = out["cosim_runs"][n]
        tgt = out["targets"].get(f"cosim_overhead[{n}]")
        met = ("yes" if tgt["met"] else "NO") if tgt else ""
        rng = f"{s['min']:.3f}-{s['max']:.3f}" if s["n"] > 1 else "n=1"
        lines.append(f"| ego overhead, {n} background vehicles | {ratio:.3f} | {rng} | {tgt['target'] if tgt else ''} "
                     f"| {met} | ego run {r['ego_loop_s']['median']:.2f} s / SUMO-driven {r['sumo_driven_loop_s']['median']:.2f} s, "
                     f"{r['steps'][0]} steps ({r['ego_overhead_us_per_step']:.0f} us/step) |")
    lines += [f"note: {n}" for n in out["notes"]]
    return "\n".join(lines)


def _atomic_bytes(file: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{file.name}.", dir=file.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o644)
        os.replace(tmp, file)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(file: Path, out: dict) -> None:
    text = json.dumps(out, indent=1, default=float) + "\n"
    _atomic_bytes(file, lambda fh: fh.write(text.encode()))


def write_plots(json_file: Path, out: dict, raw: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = json_file.parent / json_file.stem
    files = []

    counts = sorted(raw["cosim"], key=int)
    n = np.array([int(c) for c in counts])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for key, label, color in (("ego_loop_s", "ego run (MPC, moveToXY)", "tab:red"),
                              ("sumo_driven_loop_s", "SUMO drives the vehicle", "tab:blue")):
        med = np.array([statistics.median(raw["cosim"][c][key]) for c in counts])
        lo = med - np.array([min(raw["cosim"][c][key]) for c in counts])
        hi = np.array([max(raw["cosim"][c][key]) for c in counts]) - med
        ax.errorbar(n, med, yerr=[lo, hi], marker="o", capsize=3, label=label, color=color)
    ax.set_xlabel("background vehicles")
    ax.set_ylabel("loop wall time [s]")
    ax.set_title("r11 -> r15 on Fig. 1 (SUMO start-up excluded)")
    ax.legend()
    ax.grid(alpha=0.3)
    ratio = np.array([out["cosim_overhead"][c] for c in counts])
    ax2.plot(n, ratio, marker="o", color="k")
    for x, r in zip(n, ratio):
        ax2.annotate(f"{r:.2f}", (x, r), textcoords="offset points", xytext=(6, 6))
    ax2.axhline(1.2, color="tab:red", ls="--", label="target at 200 vehicles: 1.2")
    ax2.axhline(1.0, color="0.5", lw=0.8)
    ax2.set_xlabel("background vehicles")
    ax2.set_ylabel("wall(ego run) / wall(SUMO-driven)")
    ax2.set_title("ego overhead (median ratio of back-to-back pairs)")
    ax2.set_ylim(0, max(ratio.max() * 1.15, 1.5))
    ax2.legend()
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    files.append(_save(fig, Path(f"{stem}_cosim.png")))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    us, cv = raw["step_us"], raw["cvxpy_us"]
    lo = max(min(us.min(), cv.min() if cv.size else us.min()) * 0.8, 1.0)
    hi = max(us.max(), cv.max() if cv.size else us.max()) * 1.2
    bins = np.geomspace(lo, hi, 120)
    ax.hist(us, bins=bins, color="tab:blue", alpha=0.8, label=f"our step (median {np.median(us):.1f} us, n={us.size})")
    if cv.size:
        ax.hist(cv, bins=bins, color="tab:orange", alpha=0.8,
                label=f"cvxpy + OSQP (median {np.median(cv):.0f} us, n={cv.size})")
    ax.axvline(40.0, color="tab:red", ls="--", label="target 40 us")
    ax.axvline(float(np.percentile(us, 99)), color="tab:blue", ls=":", label=f"our p99 {np.percentile(us, 99):.0f} us")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("controller step time [us]")
    ax.set_ylabel("steps (log)")
    ax.set_title("MPC step time, r11->r15-shaped path at 3 m/s")
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.append(_save(fig, Path(f"{stem}_controller.png")))
    plt.close(fig)
    return files


def _save(fig, file: Path) -> Path:
    _atomic_bytes(file, lambda fh: fig.savefig(fh, format="png", dpi=110))
    return file


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="Run every benchmark (routing, geometry, planning, control, co-simulation) and print a table "
                    "of medians against the targets.")
    parser.add_argument("--quick", action="store_true",
                        help="fewer calls per run and a short co-simulation sweep (0 and 200 background vehicles, "
                             "one pair each): under a minute on 2 cores; the full run takes a few minutes")
    parser.add_argument("--json", metavar="FILE",
                        help="also write all figures, their spreads and the machine to FILE (atomically), and "
                             "the plots FILE-stem_cosim.png and FILE-stem_controller.png next to it")
    args = parser.parse_args(argv)
    json_file = Path(args.json) if args.json else None
    if json_file is not None:
        folder = json_file.parent
        if json_file.is_dir() or not folder.is_dir() or not os.access(folder, os.W_OK):
            print(f"error: cannot write {json_file}: {'is a directory' if json_file.is_dir() else 'folder missing or not writable'}",
                  file=sys.stderr)
            return 2
    try:
        out, raw = gather(args.quick, log=lambda msg: print(f"[bench] {msg}", file=sys.stderr, flush=True))
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    command = "python tools/bench.py" + (" --quick" if args.quick else "") + (f" --json {args.json}" if args.json else "")
    print(table(out, command))
    if json_file is not None:
        out["plots"] = [p.name for p in write_plots(json_file, out, raw)]
        write_json(json_file, out)
        print(f"wrote {json_file} and {', '.join(out['plots'])} ({out['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

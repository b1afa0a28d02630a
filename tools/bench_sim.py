"""Co-simulation benchmark on the Fig. 1 network (libsumo, the options `run_scenario` uses:
sublane model, fringe-only background traffic, ego fcd-output):

- r11 -> r15 without traffic through `run_scenario` (MPC ego): the stepping loop's wall time,
  SUMO's start-up excluded (target <= 1 s), and its number of steps;
- the ego's overhead: wall(ego run) / wall(same run with SUMO driving that vehicle itself) with 0,
  100, 200, 400 background vehicles (target <= 1.2 at 200). The ego run is `run_scenario`; the
  SUMO-driven run starts SUMO with the same command line and background route file, adds a
  vehicle of the ego's body on the plan's edges at the set speed and steps the same number of
  steps. Each pair is run back to back; the figure is the median ratio over the pairs.

    /work/venv/bin/python tools/bench_sim.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from sumo_crossroads.sim.safety import SpeedParams
from sumo_crossroads.sim.scenario import RunConfig, run_scenario
from sumo_crossroads.sim.sumo import FCD_DEVICE_PARAM, close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import BACKGROUND_FILE

FULL_COUNTS = (0, 100, 200, 400)
QUICK_COUNTS = (0, 200)


def _ego_run(config: RunConfig) -> dict:
    result = run_scenario(config, progress=False)
    m = result.metrics
    return {"loop_s": m["wall_time_loop_s"], "start_s": m["wall_time_sumo_start_s"], "steps": m["steps"],
            "reached": m["reached_destination"], "collisions": m["collisions_total"], "plan": result.plan}


def _with_fcd_device(route_file: Path, veh_ids: frozenset[str], out_file: Path) -> Path:
    """A copy of `route_file` whose vehicles `veh_ids` carry the fcd device (a vehicle parameter)."""
    tree = ET.parse(route_file)
    for el in tree.getroot():
        if el.tag in ("vehicle", "trip") and el.get("id") in veh_ids:
            ET.SubElement(el, "param", key=FCD_DEVICE_PARAM, value="true")
    tree.write(out_file, encoding="UTF-8", xml_declaration=True)
    return out_file


def _sumo_driven_loop_s(config: RunConfig, plan, run_dir: Path, steps: int, cpu: list | None = None,
                        slow: frozenset[str] = frozenset(), fcd_ids: frozenset[str] = frozenset()) -> float:
    """Wall time of `steps` steps with SUMO driving a vehicle of the ego's body along the ego's
    `plan` (same command line and background traffic as the ego run of `config`), close included;
    the process's CPU time over the same span is appended to `cpu` when given. The background
    vehicles `slow` drive no faster than the share's set speed (as the egos that took them over);
    those in `fcd_ids` are recorded in the fcd-output as egos are (the same outputs)."""
    routes = [Path(config.out_dir) / BACKGROUND_FILE] if config.traffic > 0 else []
    run_dir.mkdir(parents=True, exist_ok=True)
    if fcd_ids and routes:
        routes = [_with_fcd_device(routes[0], fcd_ids, run_dir / BACKGROUND_FILE)]
    cmd = sumo_command(config.net_path, run_dir, step_length=config.mpc.sampling_period_s, seed=config.seed,
                       routes=routes, fcd=config.fcd, lateral_resolution=config.lateral_resolution_m,
                       extra=config.sumo_args, trips=True)  # the ego run's outputs (ssm.xml into run_dir)
    body, v, speed = config.vehicle, config.speed_mps, SpeedParams()
    sim = start_sumo(cmd, backend=config.backend)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        vt = sim.vehicletype
        vt.copy("DEFAULT_VEHTYPE", "ego")
        vt.setLength("ego", body.length_m)
        vt.setWidth("ego", body.width_m)
        vt.setMaxSpeed("ego", v)
        vt.setMinGap("ego", speed.min_gap_m)
        vt.setAccel("ego", speed.accel_mps2)
        vt.setDecel("ego", speed.decel_mps2)
        vt.setEmergencyDecel("ego", speed.emergency_decel_mps2)
        vt.setParameter("ego", FCD_DEVICE_PARAM, "true")
        vt.setParameter("ego", "has.ssm.device", "true")  # the ego run's outputs: SUMO's SSM device on it
        sim.route.add("ego__route", list(plan.edges))
        sim.vehicle.add("ego", "ego__route", typeID="ego", depart="now", departLane=str(plan.maneuvers[0].from_lane),
                        departPos=str(plan.depart_pos), departSpeed=str(v))
        for _ in range(steps):
            sim.simulationStep()
            if slow:
                for veh_id in sim.simulation.getDepartedIDList():
                    if veh_id in slow:
                        sim.vehicle.setMaxSpeed(veh_id, config.share_set_speed_mps)
    finally:
        close_sumo(sim)
    if cpu is not None:
        cpu.append(time.process_time() - c0)
    return time.perf_counter() - t0


def _pairs(tmp: Path, vehicles: int, repeats: int) -> list[dict]:
    """`repeats` ego runs with `vehicles` background vehicles, each followed by the same run with
    SUMO driving the vehicle."""
    runs = []
    for k in range(repeats):
        config = RunConfig(out_dir=str(tmp / f"bg{vehicles}_{k}"), traffic=vehicles, figures=False)
        r = _ego_run(config)
        r["sumo_driven_loop_s"] = _sumo_driven_loop_s(config, r["plan"], tmp / f"bg{vehicles}_{k}_sumo", r["steps"])
        runs.append(r)
    return runs


def _summary(runs: list[dict]) -> dict:
    return {"ego_loop_s": [r["loop_s"] for r in runs], "sumo_driven_loop_s": [r["sumo_driven_loop_s"] for r in runs],
            "ratio": [r["loop_s"] / r["sumo_driven_loop_s"] for r in runs], "steps": [r["steps"] for r in runs],
            "sumo_start_s": [r["start_s"] for r in runs], "ego_reached": all(r["reached"] for r in runs),
            "max_collisions": max(r["collisions"] for r in runs)}


def run(quick: bool = False, counts: tuple[int, ...] | None = None, repeats: int | None = None) -> dict:
    """Raw samples (lists, one entry per timed repeat) and their medians. The no-traffic figures
    come from the ego runs of the 0-vehicle pairs (after one untimed warm-up run)."""
    counts = counts if counts is not None else (QUICK_COUNTS if quick else FULL_COUNTS)
    if repeats is None:
        repeats = 1 if quick else 5
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        tmp = Path(tmp)
        _ego_run(RunConfig(out_dir=str(tmp / "warmup"), figures=False, max_time_s=5.0))
        cosim = {}
        for n in sorted(set(counts) | {0}):
            # the 0-vehicle pairs give the no-traffic figures: at least three
            k = max(repeats, 3) if n == 0 else repeats if n <= 200 else max(min(repeats, 3), 1)
            cosim[str(n)] = _summary(_pairs(tmp, n, k))
    plain = cosim["0"]
    out = {
        "scenario_no_traffic_wall_s": statistics.median(plain["ego_loop_s"]),
        "scenario_sumo_start_s": statistics.median(plain["sumo_start_s"]),
        "scenario_steps": int(statistics.median(plain["steps"])),
        "cosim_overhead": {n: statistics.median(c["ratio"]) for n, c in cosim.items()},
        "cosim": cosim,
    }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="0 and 200 background vehicles, one ego / SUMO-driven pair (three at 0); "
                             "full: 0, 100, 200, 400 vehicles, five pairs each (three at 400)")
    args = parser.parse_args(argv)
    r = run(args.quick)
    print(f"r11 -> r15, no traffic: {r['scenario_steps']} steps, loop {r['scenario_no_traffic_wall_s']:.3f} s "
          f"(SUMO start-up {r['scenario_sumo_start_s']:.3f} s)")
    for n, c in r["cosim"].items():
        print(f"{n:>4} background vehicles: ego {statistics.median(c['ego_loop_s']):.2f} s, SUMO-driven "
              f"{statistics.median(c['sumo_driven_loop_s']):.2f} s over {c['steps'][0]} steps -> "
              f"ratio {r['cosim_overhead'][n]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

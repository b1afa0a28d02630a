"""Geometry benchmark: one turn solve, sampling a 500 m path at 0.01 m, projecting one point with a
hint (the MPC's per-step call), and evaluating the path at 1 and 5 arc lengths.

    /work/venv/bin/python tools/bench_geometry.py           # full repetitions
    /work/venv/bin/python tools/bench_geometry.py --quick   # fewer repetitions
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np

from sumo_crossroads.geometry import Path, Pose, lane_change, solve_half_turn, turn


def _median_us(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e6 * statistics.median(times)


def route_like_path() -> Path:
    """About 500 m like a planned route: straights, two lane changes (3 m over 15 m), two 90 degree
    turns (xc 5 m, kappa_max 0.2)."""
    path = Path.line(Pose(0.0, 0.0, 0.0), 80.0)
    for piece in (
        lambda p: lane_change(p, 3.0, 15.0, 0.2),
        lambda p: Path.line(p, 60.0),
        lambda p: turn(p, math.pi / 2, 5.0, 0.2),
        lambda p: Path.line(p, 110.0),
        lambda p: turn(p, -math.pi / 2, 5.0, 0.2),
        lambda p: Path.line(p, 70.0),
        lambda p: lane_change(p, -3.0, 15.0, 0.2),
    ):
        path = path + piece(path.end_pose)
    return path + Path.line(path.end_pose, 500.0 - path.length)


def all_clothoid_path() -> Path:
    """500 m of back-to-back lane changes: every point on a clothoid (the slow case)."""
    path = lane_change(Pose(0.0, 0.0, 0.0), 3.0, 15.0, 0.2)
    while path.length < 500.0 - 16.0:
        path = path + lane_change(path.end_pose, 3.0 if len(path.primitives) % 8 else -3.0, 15.0, 0.2)
    return path


def run(quick: bool) -> dict:
    reps = 200 if quick else 2000
    sample_reps = 5 if quick else 30
    route, clothoids = route_like_path(), all_clothoid_path()
    rng = np.random.default_rng(1)
    s_true = rng.uniform(0.0, route.length, 200)
    x, y, th, _ = route.evaluate(s_true)
    offsets = rng.uniform(-1.0, 1.0, s_true.size)
    points = np.stack([x - offsets * np.sin(th), y + offsets * np.cos(th)], axis=1)
    route.project(points[0], float(s_true[0]))  # builds the dense samples once
    k = iter(range(10**9))

    def project_one():
        i = next(k) % s_true.size
        route.project(points[i], float(s_true[i]) - 0.15)  # hint: last step's s at 3 m/s, 0.05 s

    horizon = np.linspace(100.0, 100.75, 5)
    worst = max(abs(route.project(points[i], float(s_true[i]) - 0.15)[0] - s_true[i]) for i in range(s_true.size))
    return {
        "half_turn_solve_us": round(_median_us(lambda: solve_half_turn(math.pi / 4, 5.0, 0.2), reps), 1),
        "turn_path_us": round(_median_us(lambda: turn(Pose(0.0, 0.0, 0.0), math.pi / 2, 5.0, 0.2), reps), 1),
        "route_length_m": round(route.length, 3),
        "route_sample_0.01m_ms": round(1e-3 * _median_us(lambda: route.sample(0.01), sample_reps), 2),
        "clothoid_path_length_m": round(clothoids.length, 3),
        "clothoid_sample_0.01m_ms": round(1e-3 * _median_us(lambda: clothoids.sample(0.01), sample_reps), 2),
        "project_one_hint_us": round(_median_us(project_one, reps), 1),
        "project_worst_s_error_m": float(f"{worst:.3g}"),
        "project_200_no_hint_ms": round(1e-3 * _median_us(lambda: route.project(points), sample_reps), 2),
        "evaluate_1_us": round(_median_us(lambda: route.evaluate(100.3), reps), 1),
        "evaluate_5_us": round(_median_us(lambda: route.evaluate(horizon), reps), 1),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (200 and 5 instead of 2000 and 30)")
    print(json.dumps(run(parser.parse_args().quick), indent=2))

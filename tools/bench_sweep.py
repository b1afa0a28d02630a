"""Sweep benchmark: one spec of Fig. 1 runs (routes x background traffic x seeds, 3 m/s, no
figures, ego fcd) swept

- with 1 and with 2 local workers: throughput in runs per minute (target: 2 workers >= 1.7x one,
  on 2 free cores), and the runs in flight on average with 2 workers (the pool's concurrency,
  which does not depend on other load on the machine);
- the sweep machinery's overhead per run with 1 worker: (sweep wall time - the sum of the time
  spent inside run_scenario) / runs, against the mean time inside run_scenario (target <= 5 %):
  spec loading, a process per run, records and results files (the forkserver's start, once
  per process, is reported apart as forkserver_start_s);
- through a Dask scheduler and two `dask worker --no-nanny --nthreads 1` on 127.0.0.1 against the
  pool of 2 workers (target: Dask wall time within 10 % of the pool's): `--pairs` pool and Dask
  sweeps alternated (which goes first swapped each pair, so that both see the same load from
  other processes on the machine; the cluster's processes are paused while the pool runs), the
  ratio of each pair and their median; the cluster's start and each side's warm-up (its fork
  servers) are outside the measured sweeps on both sides. Skipped without the `distributed`
  extra.

Each sweep starts from an empty directory (nothing resumed).

    python tools/bench_sweep.py [--quick] [--pairs N] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sumo_crossroads.sweep import load_spec, sweep
from sumo_crossroads.sweep.worker import start_workers

FULL = {"routes": '[["r11", "r15"], ["r5", "r10"], ["r2", "r6"]]', "traffic": "[0, 50]", "seed": "[1, 2]"}
QUICK = {"routes": '[["r11", "r15"], ["r5", "r10"]]', "traffic": "[0, 20]", "seed": "[1]"}
SPEC = """
[defaults]
speed = 3.0
figures = false

[[scenario]]
name = "fig1"
routes = {routes}

[matrix]
traffic = {traffic}
seed = {seed}

[criteria]
reached_destination = true
"""


def _spec(folder: Path, quick: bool) -> Path:
    file = folder / "bench_sweep.toml"
    file.write_text(SPEC.format(**(QUICK if quick else FULL)))
    return file


def _timed_sweep(spec, out: Path, **kwargs) -> dict:
    t0 = time.perf_counter()
    result = sweep(spec, out, plots=False, progress=False, resume=False, **kwargs)
    wall = time.perf_counter() - t0
    records = [json.loads((out / "runs" / r["id"] / "record.json").read_text()) for r in result.rows]
    records = [r for r in records if "run_scenario_s" in r]  # a crashed run has no time inside run_scenario
    return {"wall_s": wall, "runs": len(result.rows), "passed": result.counts["passed"],
            "runs_per_min": 60.0 * len(result.rows) / wall, "run_wall_s": [r["run_scenario_s"] for r in records],
            "process_overhead_s": [r["wall_time_s"] - r["run_scenario_s"] for r in records],
            "concurrency": sum(r["wall_time_s"] for r in records) / wall}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_cluster(folder: Path):
    """(address, processes) of a scheduler and two no-nanny single-thread workers on 127.0.0.1,
    or None without distributed."""
    try:
        import distributed
    except ImportError:
        return None
    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    cmds = [[dask, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"]]
    cmds += [[dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny", "--no-dashboard"]] * 2
    procs = []
    for k, cmd in enumerate(cmds):
        procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=folder))
        if k == 0:
            time.sleep(1.0)
    with distributed.Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)
    return address, procs


@contextlib.contextmanager
def _paused(procs):
    """The scheduler and workers stopped (SIGSTOP) meanwhile: idle, they still take about 2 % of a
    core each (event loop ticks, heartbeats, system monitor)."""
    for p in procs:
        p.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        for p in procs:
            p.send_signal(signal.SIGCONT)


def _stop(procs) -> None:
    for p in reversed(procs):
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run(quick: bool = False, log=lambda msg: None, dask: bool = True, pairs: int = 3) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        tmp = Path(tmp)
        spec = load_spec(_spec(tmp, quick))
        n = len(spec.tasks())
        log(f"sweep: {n} runs, 1 worker")
        t0 = time.perf_counter()
        start_workers()  # once per process: reported apart, not spread over the runs
        forkserver_s = time.perf_counter() - t0
        if not quick:  # warm the caches (SUMO, page cache)
            sweep(spec, tmp / "warm", workers=1, plots=False, progress=False)
        one = _timed_sweep(spec, tmp / "w1", workers=1)
        log(f"sweep: {n} runs, 2 workers")
        two = _timed_sweep(spec, tmp / "w2", workers=2)
        out = {
            "runs": n, "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
            "forkserver_start_s": forkserver_s,
            "runs_per_min_1_worker": one["runs_per_min"], "runs_per_min_2_workers": two["runs_per_min"],
            "speedup_2_workers": two["runs_per_min"] / one["runs_per_min"],
            # runs in flight on average (sum of the runs' wall times / sweep wall time): what the
            # pool reaches whatever the load; the speed-up needs free cores besides
            "concurrency_2_workers": two["concurrency"],
            "mean_run_wall_s": statistics.mean(one["run_wall_s"]),
            "overhead_per_run_s": (one["wall_s"] - sum(one["run_wall_s"])) / n,
            "process_overhead_per_run_s": statistics.median(one["process_overhead_s"]),
            "all_passed": one["passed"] == two["passed"] == n,
        }
        out["overhead_fraction"] = out["overhead_per_run_s"] / out["mean_run_wall_s"]
        out["dask_runs_per_min"] = out["dask_vs_pool_wall"] = out["dask_vs_pool_pairs"] = None
        if not dask:
            out["notes"] = ["Dask not measured (quick)"]
            return out
        cluster = _dask_cluster(tmp)
        if cluster is None:
            out["notes"] = ["distributed is not installed: no Dask figures (pip install -e \".[distributed]\")"]
            return out
        address, procs = cluster
        try:
            log(f"sweep: {n} runs, Dask on 127.0.0.1 (2 workers) against the pool, {pairs} pairs")
            sweep(spec, tmp / "dask-warm", scheduler=address, plots=False, progress=False)  # forkservers start
            pool_s, dask_s = [], []
            for k in range(pairs):  # alternated, the first of a pair swapped each time: both see the same load
                for backend in (("pool", "dask") if k % 2 == 0 else ("dask", "pool")):
                    if backend == "pool":
                        with _paused(procs):  # the pool alone, as the cluster was not there
                            pool_s.append(_timed_sweep(spec, tmp / f"pool{k}", workers=2))
                    else:
                        dask_s.append(_timed_sweep(spec, tmp / f"dask{k}", scheduler=address))
        finally:
            _stop(procs)
        ratios = [d["wall_s"] / p["wall_s"] for d, p in zip(dask_s, pool_s)]
        out["dask_vs_pool_pairs"] = ratios
        out["dask_vs_pool_wall"] = statistics.median(ratios)
        out["dask_runs_per_min"] = statistics.median(d["runs_per_min"] for d in dask_s)
        out["dask_concurrency"] = statistics.median(d["concurrency"] for d in dask_s)
        out["pool_concurrency_in_pairs"] = statistics.median(p["concurrency"] for p in pool_s)
        # a run's wall time seen by its caller minus its time in run_scenario: fork, imports, exit
        out["dask_process_overhead_per_run_s"] = statistics.median(x for d in dask_s for x in d["process_overhead_s"])
        out["pool_process_overhead_in_pairs_s"] = statistics.median(x for p in pool_s for x in p["process_overhead_s"])
        out["all_passed"] = out["all_passed"] and all(r["passed"] == n for r in dask_s + pool_s)
        return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="4 short runs instead of 12")
    parser.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask comparison")
    parser.add_argument("--pairs", type=int, default=3, metavar="N",
                        help="pool and Dask sweeps compared N times, alternated (default 3)")
    args = parser.parse_args(argv)
    out = run(args.quick, dask=not args.no_dask, pairs=args.pairs, log=lambda msg: print(f"[bench_sweep] {msg}", file=sys.stderr, flush=True))
    for key, value in out.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

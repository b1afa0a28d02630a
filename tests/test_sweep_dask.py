"""The sweep on a real Dask cluster on 127.0.0.1: a `dask scheduler` and two `dask worker`s (one
under a nanny, whose worker process is daemonic, so its runs go through `python -m
sumo_crossroads.sweep.worker`; one without, forking its runs) give the same metrics as the local
process pool."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from sumo_crossroads.cli import main  # noqa: E402
from sumo_crossroads.network import build_grid  # noqa: E402

HOST = "127.0.0.1"
DASK = str(Path(sys.executable).with_name("dask"))
SPEC = """
[defaults]
speed = 8.0
figures = false
fcd = "none"

[[scenario]]
name = "fig1"
routes = [["r11", "r15"]]

[[scenario]]
name = "grid"
net = "grid/grid2x2.net.xml"
routes = [["r2", "r12"]]

[matrix]
traffic = [0, 8]
model = ["paper", "bicycle"]

[criteria]
reached_destination = true
max_abs_lateral_error_m = { max = 0.4 }
"""
WALL_KEYS = {"wall_time_s", "wall_time_sumo_start_s", "wall_time_loop_s"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The scheduler's address; the scheduler and workers are stopped afterwards."""
    if not Path(DASK).exists():
        pytest.skip("the dask command is not installed")
    logs = tmp_path_factory.mktemp("dask")
    address = f"tcp://{HOST}:{_free_port()}"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="True")
    common = ["--no-dashboard"]
    cmds = [
        [DASK, "scheduler", "--host", HOST, "--port", address.rsplit(":", 1)[1], *common],
        [DASK, "worker", address, "--host", HOST, "--nthreads", "1", "--nworkers", "1", *common],
        [DASK, "worker", address, "--host", HOST, "--nthreads", "1", "--no-nanny", *common],
    ]
    procs = []
    try:
        for k, cmd in enumerate(cmds):
            log = open(logs / f"{k}.log", "wb")
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=logs))
            if k == 0:
                time.sleep(1.0)
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


class _Watch:
    """The most sweep runs seen on one worker (running or waiting there) while the block runs,
    sampled every 20 ms through a client of its own."""

    def __init__(self, address: str):
        self.client = distributed.Client(address, timeout="10s", set_as_default=False)
        self.most_per_worker = self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _poll(self) -> None:
        while not self._stop.wait(0.02):
            per_worker = self.client.processing()
            self.most_per_worker = max([self.most_per_worker] + [
                sum(str(k).startswith("sweep-") for k in keys) for keys in per_worker.values()])
            self.samples += 1

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.client.close()


def _records(out: Path) -> dict[str, dict]:
    return {json.loads(line)["id"]: json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()}


def _sim_metrics(m: dict) -> dict:
    m = {k: v for k, v in m.items() if k not in WALL_KEYS}
    m["parameters"] = {k: v for k, v in m["parameters"].items() if k != "out_dir"}
    return m


def test_dask_cluster_gives_the_metrics_of_the_local_pool(cluster, tmp_path, capsys):
    build_grid(tmp_path / "grid", 2, 2)
    spec = tmp_path / "sweep.toml"
    spec.write_text(SPEC)
    local, remote = tmp_path / "local", tmp_path / "dask"
    assert main(["sweep", str(spec), "--out", str(local), "--workers", "2", "--quiet", "--no-plots"]) == 0
    with _Watch(cluster) as watch:
        assert main(["sweep", str(spec), "--out", str(remote), "--scheduler", cluster, "--quiet", "--no-plots"]) == 0
    # a run per worker thread at a time, none waiting on a worker while another may be idle
    assert watch.samples > 0 and watch.most_per_worker == 1
    a, b = _records(local), _records(remote)
    assert list(a) == list(b) and len(a) == 8
    for run_id in a:
        assert b[run_id]["status"] == "passed"
        assert _sim_metrics(b[run_id]["metrics"]) == _sim_metrics(a[run_id]["metrics"])
        assert (remote / "runs" / run_id / "metrics.json").exists()
    # both kinds of Dask worker ran runs: the nanny's through a subprocess, the other by fork
    how = {json.loads((remote / "runs" / r / "record.json").read_text())["process"] for r in b}
    assert how == {"fork", "subprocess"}
    # resume through Dask too: nothing to run, same results
    assert main(["sweep", str(spec), "--out", str(remote), "--scheduler", cluster, "--quiet", "--no-plots"]) == 0
    assert _records(remote) == b

"""One sweep run in its own process (libsumo runs one simulation per process): `run_isolated`
forks a child from a forkserver that has this package and the main script imported (a few ms,
no import cost),
or, inside a daemonic process such as a Dask nanny's worker, runs `python -m
sumo_crossroads.sweep.worker`. A child that dies (SUMO segfault, killed) is an error outcome,
never an exception of the caller.

An outcome is plain JSON data: {"outcome": "finished" | "error" | "interrupted", "metrics":
metrics.json's dict or None, "error": message or None, "run_scenario_s": the time spent in
run_scenario, "wall_time_s": the run's wall time seen from the caller, process start included,
"process": "fork" | "subprocess"}."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict
from pathlib import Path

from ..errors import CrossroadsError
from ..sim.scenario import run_scenario
from .spec import RunTask, run_config

_CONTEXT = multiprocessing.get_context("forkserver")
# libsumo too: start_sumo imports it lazily, 0.1 s that every run would pay again. "__main__":
# the forkserver imports the main script once, so that children do not run it again each (the
# `dask worker` script imports the Dask CLI: 0.13-0.4 s a run, measured at a load average of
# 5-8 on 2 cores); that needs _start_forkserver
_CONTEXT.set_forkserver_preload(["__main__", __name__, "libsumo"])
_FORKSERVER_LOCK = threading.Lock()
_LIVE: set = set()  # running children (Process or Popen), to stop them on Ctrl-C
_LIVE_LOCK = threading.Lock()
_STOPPING = threading.Event()  # set by stop_all: no new child starts


def run_task(task: dict, run_dir: str) -> dict:
    """Run the task in this process; the outcome without wall_time_s."""
    config = run_config(RunTask(**task), run_dir)
    t0 = time.perf_counter()
    try:
        result = run_scenario(config, progress=False)
    except KeyboardInterrupt:
        return {"outcome": "interrupted", "metrics": None, "error": "interrupted"}
    except (CrossroadsError, ValueError, OSError) as exc:
        return {"outcome": "error", "metrics": _read_metrics(run_dir), "error": str(exc),
                "run_scenario_s": time.perf_counter() - t0}
    return {"outcome": "finished", "metrics": json.loads(json.dumps(result.metrics)), "error": None,
            "run_scenario_s": time.perf_counter() - t0}


def _read_metrics(run_dir: str) -> dict | None:
    try:
        return json.loads((Path(run_dir) / "metrics.json").read_text())
    except (OSError, ValueError):
        return None


def run_isolated(task: RunTask | dict, run_dir: str | Path) -> dict:
    """Run the task in a child process and return its outcome (see the module doc)."""
    task = asdict(task) if isinstance(task, RunTask) else task
    t0 = time.perf_counter()
    if _STOPPING.is_set():
        return {"outcome": "interrupted", "metrics": None, "error": "interrupted", "wall_time_s": 0.0}
    if multiprocessing.current_process().daemon:
        outcome, how = _run_in_subprocess(task, str(run_dir)), "subprocess"
    else:
        outcome, how = _run_in_fork(task, str(run_dir)), "fork"
    outcome["wall_time_s"] = time.perf_counter() - t0
    outcome["process"] = how
    return outcome


def _child(conn, task: dict, run_dir: str) -> None:
    try:
        outcome = run_task(task, run_dir)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, not a traceback
        outcome = {"outcome": "error", "metrics": None, "error": f"{type(exc).__name__}: {exc}"}
    conn.send(outcome)
    conn.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # the outcome is sent: skip the interpreter's teardown (10-20 ms a run)


def _start_forkserver() -> None:
    """Start the forkserver unless it runs, telling it the main script's path so that its
    "__main__" preload imports it. CPython 3.11's ForkServer.ensure_running passes it only under
    the key "main_path", which spawn.get_preparation_data never makes ("init_main_from_path"):
    without this the preload is a no-op and every run process runs the main script again
    (prepare -> _fixup_main_from_path). Cheap when the forkserver runs already."""
    from multiprocessing import forkserver, spawn

    with _FORKSERVER_LOCK:
        original = spawn.get_preparation_data

        def with_main_path(name):
            data = original(name)
            if "init_main_from_path" in data:
                data.setdefault("main_path", data["init_main_from_path"])
            return data

        spawn.get_preparation_data = with_main_path  # an extra key: prepare() ignores it
        try:
            forkserver.ensure_running()
        finally:
            spawn.get_preparation_data = original


def _run_in_fork(task: dict, run_dir: str) -> dict:
    _start_forkserver()
    receive, send = _CONTEXT.Pipe(duplex=False)
    proc = _CONTEXT.Process(target=_child, args=(send, task, run_dir), name=f"sweep-{task['run_id']}")
    with _LIVE_LOCK:
        _LIVE.add(proc)
    try:
        proc.start()
        send.close()
        if _STOPPING.is_set():
            proc.terminate()
        try:
            outcome = receive.recv()
        except EOFError:  # the child died without answering
            outcome = None
        proc.join()
    finally:
        receive.close()
        with _LIVE_LOCK:
            _LIVE.discard(proc)
    return outcome if outcome is not None else _crash(proc.exitcode)


def _run_in_subprocess(task: dict, run_dir: str) -> dict:
    fd, answer = tempfile.mkstemp(prefix="sweep-outcome-", suffix=".json")
    os.close(fd)
    try:
        proc = subprocess.Popen([sys.executable, "-m", __name__, run_dir, answer], stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with _LIVE_LOCK:
            _LIVE.add(proc)
        if _STOPPING.is_set():
            proc.terminate()
        try:
            proc.communicate(json.dumps(task).encode())
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
        text = Path(answer).read_text()
        return json.loads(text) if proc.returncode == 0 and text else _crash(proc.returncode)
    finally:
        Path(answer).unlink(missing_ok=True)


def _crash(exitcode: int | None) -> dict:
    if exitcode is not None and exitcode < 0:
        try:
            what = f"signal {-exitcode} ({signal.Signals(-exitcode).name})"
        except ValueError:
            what = f"signal {-exitcode}"
    else:
        what = f"exit status {exitcode}"
    return {"outcome": "error", "metrics": None, "error": f"run process crashed: {what}"}


def start_workers() -> None:
    """Start the forkserver now and wait until it forks (once per process, about a second: it
    imports the package), so that its start is not counted in the first runs' wall time."""
    if not multiprocessing.current_process().daemon:
        _start_forkserver()
        proc = _CONTEXT.Process(target=_noop, name="sweep-warm-up")
        proc.start()
        proc.join()


def _noop() -> None:
    pass


def stop_all() -> None:
    """Terminate every running child and start no new one (Ctrl-C); `allow_runs` undoes it."""
    _STOPPING.set()
    with _LIVE_LOCK:
        live = list(_LIVE)
    for proc in live:
        try:
            proc.terminate()
        except (OSError, AttributeError):
            pass


def allow_runs() -> None:
    _STOPPING.clear()


def _main(argv: list[str]) -> int:
    run_dir, answer = argv
    task = json.loads(sys.stdin.read())
    outcome = run_task(task, run_dir)
    Path(answer).write_text(json.dumps(outcome))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))

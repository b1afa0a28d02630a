"""`sweep(spec, out_dir)`: run the spec's runs (this shard's, those not finished already) on a
local pool of worker processes or a Dask cluster, record each run as it finishes in
DIR/runs/<id>/record.json, and write the results (see `results`)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path

from ..fileio import write_atomic
from .results import SweepResult, evaluate, write_results
from .spec import RunTask, SpecError, SweepSpec, load_spec
from .worker import allow_runs, run_isolated, start_workers, stop_all

RECORD = "record.json"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C: workers stopped; `result` holds the runs finished so far (written to disk)."""

    def __init__(self, result: SweepResult, cause: BaseException | None = None):
        super().__init__("sweep interrupted")
        self.result = result
        self.signum = getattr(cause, "signum", signal.SIGINT)  # Interrupted's: SIGINT or SIGTERM


@dataclass(frozen=True)
class Shard:
    """Shard k of n (1-based): the tasks whose position in the spec's order is k-1 modulo n."""

    k: int
    n: int

    @classmethod
    def parse(cls, text: str) -> Shard:
        try:
            k, n = (int(x) for x in text.split("/"))
        except ValueError:
            raise SpecError(f"shard must be K/N with whole numbers, got {text!r}") from None
        if not 1 <= k <= n:
            raise SpecError(f"shard K/N needs 1 <= K <= N, got {text!r}")
        return cls(k, n)

    def select(self, tasks: list[RunTask]) -> list[RunTask]:
        return tasks[self.k - 1::self.n]


def run_dir_of(out_dir: Path, task: RunTask) -> Path:
    return out_dir / "runs" / task.run_id


def read_record(out_dir: Path, task: RunTask) -> dict | None:
    """The finished record of `task` in out_dir, if one exists with the same parameters."""
    try:
        record = json.loads((run_dir_of(out_dir, task) / RECORD).read_text())
    except (OSError, ValueError):
        return None
    ok = record.get("params_hash") == task.params_hash and record.get("outcome") == "finished"
    return record if ok else None


def _write_record(out_dir: Path, task: RunTask, outcome: dict) -> dict:
    record = {"id": task.run_id, "params_hash": task.params_hash, "task": asdict(task), **outcome}
    folder = run_dir_of(out_dir, task)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / RECORD, json.dumps(record, indent=1) + "\n")
    return record


def _prepare(out_dir: Path) -> None:
    try:
        (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpecError(f"cannot create output directory {out_dir}: {exc.strerror or exc}") from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise SpecError(f"output directory {out_dir} is not writable")


def sweep(spec: SweepSpec | str | Path, out_dir: str | Path, workers: int | None = None,
          shard: Shard | str | None = None, scheduler: str | None = None, resume: bool = True,
          plots: bool = True, progress: bool | None = None) -> SweepResult:
    """Run the sweep (see the module doc). `workers` local processes (default: the number of
    cores); with `scheduler` (e.g. "tcp://host:8786") the runs go to that Dask cluster instead.
    Bad input raises SpecError before any run; Ctrl-C stops the workers, writes the results of
    the finished runs and raises SweepInterrupted."""
    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    shard = Shard.parse(shard) if isinstance(shard, str) else shard
    if workers is not None and workers < 1:
        raise SpecError(f"workers must be >= 1, got {workers}")
    tasks = spec.tasks()
    if shard is not None:
        tasks = shard.select(tasks)
    out_dir = Path(out_dir).resolve()
    submit = _dask_submitter(scheduler) if scheduler else None
    _prepare(out_dir)
    allow_runs()

    records: dict[str, dict] = {}
    todo = []
    for task in tasks:
        old = read_record(out_dir, task) if resume else None
        if old is not None:
            records[task.run_id] = old
        else:
            todo.append(task)
    bar = _Progress(len(tasks), len(records), progress)

    def done(task: RunTask, outcome: dict) -> None:
        if outcome["outcome"] == "interrupted":
            return
        records[task.run_id] = _write_record(out_dir, task, outcome)
        bar.update(records[task.run_id], spec)

    try:
        if submit is not None:
            submit(todo, out_dir, done)
        else:
            if todo:
                start_workers()
            _run_local(todo, out_dir, workers or os.cpu_count() or 1, done)
    except KeyboardInterrupt as exc:
        bar.close()
        result = evaluate(spec, [records[t.run_id] for t in tasks if t.run_id in records], shard)
        write_results(result, out_dir, plots=plots)
        raise SweepInterrupted(result, exc) from None
    bar.close()
    result = evaluate(spec, [records[t.run_id] for t in tasks], shard)
    write_results(result, out_dir, plots=plots)
    return result


def _run_local(tasks: list[RunTask], out_dir: Path, workers: int, done) -> None:
    """Each task in its own child process, `workers` at a time; `done(task, outcome)` in this
    thread as each finishes."""
    stop = threading.Event()

    def one(task: RunTask) -> dict:
        if stop.is_set():
            return {"outcome": "interrupted"}
        return run_isolated(task, run_dir_of(out_dir, task))

    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep")
    try:
        pending = {pool.submit(one, t): t for t in tasks}
        while pending:
            finished, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                done(pending.pop(fut), fut.result())
    except KeyboardInterrupt:
        stop.set()
        stop_all()
        raise
    finally:
        stop.set()
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_submitter(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise SpecError("--scheduler needs Dask distributed: pip install -e \".[distributed]\"") from None
    try:
        client = Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SpecError(f"cannot reach the Dask scheduler at {address}: {exc}") from None

    def submit(tasks: list[RunTask], out_dir: Path, done) -> None:
        """As many runs in flight as the cluster has worker threads, the next submitted as soon
        as one finishes (before its outcome is fetched), as the local pool does. Submitted all
        at once, the scheduler queues a second run on each worker (worker-saturation 1.1 of one
        thread rounds up to 2), so at the end a worker may go idle while another still has a
        run waiting: up to a run's time lost (with sleeps for runs: 0.89-1.13x the pool's
        schedule, against 1.02-1.05x so). The cost: a round trip to the client per run, about
        10 ms. An adaptive cluster sees no more runs than it has threads: scale it yourself."""
        from distributed import as_completed

        todo = iter(tasks)
        futures: dict = {}
        running = as_completed(loop=client.loop)
        slots = _Slots(client)

        def submit_next() -> None:
            task = next(todo, None)
            if task is not None:
                fut = client.submit(run_isolated, asdict(task), str(run_dir_of(out_dir, task)), pure=False,
                                    key=f"sweep-{task.run_id}-{task.params_hash}-{time.time_ns()}")
                futures[fut] = task
                running.add(fut)

        try:
            for _ in range(min(slots.count(), len(tasks))):
                submit_next()
            for fut in running:
                submit_next()  # to the thread this run freed, first
                for _ in range(slots.count() - running.count()):  # the cluster has grown
                    submit_next()
                task = futures.pop(fut)
                try:
                    outcome = fut.result()
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # noqa: BLE001 - a lost worker (KilledWorker), a dead connection
                    outcome = {"outcome": "error", "metrics": None, "error": f"Dask: {type(exc).__name__}: {exc}",
                               "wall_time_s": None}
                done(task, outcome)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            raise
        finally:
            client.close()

    return submit


class _Slots:
    """The number of worker threads of a Dask cluster (at least 1, so that a sweep started before
    its workers waits for them), asked of the scheduler at most once a second."""

    def __init__(self, client):
        self.client, self._count, self._at = client, 1, None

    def count(self) -> int:
        now = time.monotonic()
        if self._at is None or now - self._at >= 1.0:
            try:
                self._count = max(1, sum(self.client.nthreads().values()))
            except (OSError, TimeoutError):
                pass  # the scheduler is gone: the runs in flight end as errors
            self._at = now
        return self._count


def merge_shards(spec: SweepSpec | str | Path, shard_dirs: list[str | Path], out_dir: str | Path,
                 plots: bool = True) -> SweepResult:
    """The results of one sweep from the output directories of its shards: every run's
    directory copied into out_dir/runs/ (unless out_dir is that shard's), then the results
    written as `sweep` writes them. SpecError when a run is in none of the shard directories."""
    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out_dir = Path(out_dir).resolve()
    sources = {}
    for task in spec.tasks():
        for d in map(Path, shard_dirs):
            if read_record(d, task) is not None:
                sources[task.run_id] = d.resolve()
                break
    missing = [t.run_id for t in spec.tasks() if t.run_id not in sources]
    if missing:
        raise SpecError(f"{len(missing)} run(s) finished in none of the shard directories, e.g. {missing[0]}")
    _prepare(out_dir)
    for task in spec.tasks():
        src = run_dir_of(sources[task.run_id], task)
        if src != run_dir_of(out_dir, task):
            shutil.copytree(src, run_dir_of(out_dir, task), dirs_exist_ok=True)
    result = evaluate(spec, [read_record(out_dir, t) for t in spec.tasks()], None)
    write_results(result, out_dir, plots=plots)
    return result


class _Progress:
    """`[#####     ] 5/16 runs, 1 failed, 0 errors` on a terminal's stderr; silent otherwise."""

    def __init__(self, total: int, already: int, enabled: bool | None):
        self.total, self.count = total, already
        self.failed = self.errors = 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._draw()

    def update(self, record: dict, spec: SweepSpec) -> None:
        from .results import status_of

        self.count += 1
        status = status_of(record, spec.criteria)[0]
        self.failed += status == "failed"
        self.errors += status == "error"
        self._draw()

    def _draw(self) -> None:
        if self.enabled and self.total:
            bar = "#" * int(30 * self.count / self.total)
            sys.stderr.write(f"\r[{bar:<30}] {self.count}/{self.total} runs, {self.failed} failed, "
                             f"{self.errors} errors")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.total:
            sys.stderr.write("\n")


__all__ = ["Shard", "SweepInterrupted", "merge_shards", "read_record", "sweep"]

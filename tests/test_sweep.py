"""`sumo-crossroads sweep` on real SUMO (libsumo, one process per run): a 16-run sweep on the
Fig. 1 net and a generated grid with 2 workers, its outputs, resume, criteria judged again
without rerunning, shards merged into the whole, a crashed run, Ctrl-C, and bad specs. The
runs are short (8 m/s, little traffic, no figures, no fcd) to keep the suite fast."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import fields
from pathlib import Path

import pytest

from sumo_crossroads.cli import main
from sumo_crossroads.network import build_grid, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.scenario import RunMetrics
from sumo_crossroads.sweep import SpecError, load_spec, random_routes, sweep

WALL_KEYS = {"wall_time_s", "wall_time_sumo_start_s", "wall_time_loop_s"}
OUTPUTS = ("results.jsonl", "summary.csv", "summary.json", "junit.xml", "figures/pass_rate.png",
           "figures/distributions.png")

SPEC = """
[defaults]
speed = 8.0
figures = false
fcd = "none"
max-time = 200

[[scenario]]
name = "fig1"
net = "fig1"
routes = [["r11", "r15"], ["r5", "r10"]]

[[scenario]]
name = "grid"
net = "grid/grid2x2.net.xml"
routes = [["r2", "r12"], ["r5", "r9"]]

[matrix]
traffic = [0, 8]
seed = [1, 2]

[criteria]
reached_destination = true
collisions_ego = { max = 0 }
max_abs_lateral_error_m = { max = 0.4 }
"""


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "Traceback" not in err
    return lines[0]


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _sim_metrics(record: dict) -> dict:
    """A run's metrics without what depends on the machine (wall times) or the sweep directory."""
    m = {k: v for k, v in record["metrics"].items() if k not in WALL_KEYS}
    m["parameters"] = {k: v for k, v in m["parameters"].items() if k != "out_dir"}
    return m


@pytest.fixture(scope="module")
def spec_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("spec")
    build_grid(folder / "grid", 2, 2)
    (folder / "sweep.toml").write_text(SPEC)
    return folder


@pytest.fixture(scope="module")
def whole(spec_dir, tmp_path_factory) -> Path:
    """The 16-run sweep with 2 workers, through the CLI."""
    out = tmp_path_factory.mktemp("whole")
    assert main(["sweep", str(spec_dir / "sweep.toml"), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return out


def test_sixteen_runs_pass_with_two_workers_and_write_every_output(whole, spec_dir):
    for name in OUTPUTS:
        assert (whole / name).stat().st_size > 0, name
    assert (whole / "figures/pass_rate.png").read_bytes()[:4] == b"\x89PNG"
    records = _records(whole)
    ids = [r["id"] for r in records]
    assert len(ids) == 16 == len(set(ids))
    assert ids == [t.run_id for t in load_spec(spec_dir / "sweep.toml").tasks()]  # the spec's order
    for r in records:
        assert r["status"] == "passed" and r["passed"] and r["failures"] == [] and r["error"] is None
        assert r["wall_time_s"] >= r["metrics"]["wall_time_s"] > 0
        # the run's own metrics.json, in its own directory named by the run id
        run_metrics = json.loads((whole / "runs" / r["id"] / "metrics.json").read_text())
        assert run_metrics == r["metrics"]
        assert run_metrics["parameters"]["traffic"] == r["matrix"]["traffic"]
        assert run_metrics["parameters"]["seed"] == r["matrix"]["seed"]
        assert run_metrics["parameters"]["speed_mps"] == 8.0 and run_metrics["parameters"]["figures"] is False
        assert (r["origin"], r["destination"]) == (run_metrics["origin"], run_metrics["destination"])
        assert f"traffic={r['matrix']['traffic']}" in r["id"] and r["id"].startswith(r["scenario"] + "__")
    assert any(r["metrics"]["collisions_total"] >= 0 and (whole / "runs" / r["id"] / "background.rou.xml").exists()
               for r in records if r["matrix"]["traffic"] == 8)

    summary = json.loads((whole / "summary.json").read_text())
    assert (summary["runs"], summary["passed"], summary["failed"], summary["errors"]) == (16, 16, 0, 0)
    assert summary["scenarios"]["fig1"]["runs"] == summary["scenarios"]["grid"]["runs"] == 8
    assert {v: c["runs"] for v, c in summary["matrix"]["traffic"].items()} == {"0": 8, "8": 8}

    with open(whole / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["id"] for r in rows] == ids and {r["status"] for r in rows} == {"passed"}
    assert all(float(r["max_abs_lateral_error_m"]) <= 0.4 for r in rows)

    suites = ET.parse(whole / "junit.xml").getroot().findall("testsuite")
    assert [s.get("name") for s in suites] == ["fig1", "grid"]
    cases = [c for s in suites for c in s.findall("testcase")]
    assert sorted(c.get("name") for c in cases) == sorted(ids)
    assert not [c for c in cases if c.find("failure") is not None or c.find("error") is not None]


def test_grid_routes_are_seeded_routable_pairs(spec_dir):
    net = load_network(spec_dir / "grid" / "grid2x2.net.xml")
    pairs = random_routes(net, 4, 7)
    assert pairs == random_routes(net, 4, 7) and len(set(pairs)) == 4
    for a, b in pairs:
        assert a != b and plan(net, a, b).path.length > 0
    assert len({random_routes(net, 4, s) for s in range(1, 6)}) > 1
    with pytest.raises(SpecError, match="routable pairs"):
        random_routes(net, len(net.roads) ** 2, 7)  # more than the network's pairs
    spec = spec_dir / "random.toml"
    spec.write_text('[[scenario]]\nname = "g"\nnet = "grid/grid2x2.net.xml"\nroutes = { random = 4, seed = 7 }\n')
    assert [(t.origin, t.destination) for t in load_spec(spec).tasks()] == list(pairs)


def test_a_second_invocation_reruns_nothing(whole, spec_dir, capsys):
    before = {p: p.stat().st_mtime_ns for p in (whole / "runs").rglob("*") if p.is_file()}
    records = _records(whole)
    assert main(["sweep", str(spec_dir / "sweep.toml"), "--out", str(whole), "--quiet"]) == 0
    after = {p: p.stat().st_mtime_ns for p in (whole / "runs").rglob("*") if p.is_file()}
    assert after == before  # no run directory touched
    assert _records(whole) == records
    assert "16 runs: 16 passed" in capsys.readouterr().out


def test_an_impossible_criterion_fails_with_the_right_junit_failures(whole, spec_dir, tmp_path, capsys):
    """The same runs judged by a stricter spec: nothing is rerun (the criteria are not a run's
    parameters), the exit status is 1 and junit.xml names criterion, actual and expected."""
    out = tmp_path / "strict"
    shutil.copytree(whole, out)
    spec = tmp_path / "strict.toml"
    shutil.copytree(spec_dir / "grid", tmp_path / "grid")
    spec.write_text(SPEC.replace("max_abs_lateral_error_m = { max = 0.4 }", "ego_time_s = { max = 1.0 }\n"
                                 "steps = { min = 1, max = 3 }"))
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.json")}
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 1
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.json")} == before
    assert capsys.readouterr().out.count("FAILED ") == 16
    records = {r["id"]: r for r in _records(out)}
    for case in ET.parse(out / "junit.xml").getroot().iter("testcase"):
        metrics = records[case.get("name")]["metrics"]
        messages = sorted(f.get("message") for f in case.findall("failure"))
        assert messages == sorted([
            f"ego_time_s: actual {json.dumps(metrics['ego_time_s'])}, expected <= 1.0",
            f"steps: actual {metrics['steps']}, expected <= 3"])
        assert case.find("error") is None
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed"] == 16 and summary["failed_criteria"] == {"ego_time_s": 16, "steps": 16}


def test_shards_together_equal_the_whole(whole, spec_dir, tmp_path):
    spec = spec_dir / "sweep.toml"
    shards = [tmp_path / "s1", tmp_path / "s2"]
    for k, d in enumerate(shards, 1):
        result = sweep(spec, d, workers=2, shard=f"{k}/2", plots=False, progress=False)
        assert result.counts["runs"] == 8
    ids = [{r["id"] for r in _records(d)} for d in shards]
    assert not ids[0] & ids[1]
    merged = tmp_path / "merged"
    assert main(["sweep", str(spec), "--out", str(merged), "--merge", *map(str, shards), "--quiet"]) == 0
    got, want = _records(merged), _records(whole)
    assert [r["id"] for r in got] == [r["id"] for r in want]
    for g, w in zip(got, want):
        assert (g["status"], g["parameters"], g["params_hash"]) == (w["status"], w["parameters"], w["params_hash"])
        assert _sim_metrics(g) == _sim_metrics(w)  # SUMO and the ego are deterministic for a seed
        assert (merged / "runs" / g["id"] / "metrics.json").exists()
    for name in ("summary.json",):
        a, b = json.loads((merged / name).read_text()), json.loads((whole / name).read_text())
        assert {k: v for k, v in a.items() if k != "spec"} == {k: v for k, v in b.items() if k != "spec"}
    # a shard alone is not the whole
    assert main(["sweep", str(spec), "--out", str(tmp_path / "m2"), "--merge", str(shards[0])]) == 2


# ---- a crashed run, Ctrl-C: the sweep in a subprocess ----

CRASH_SPEC = """
[defaults]
figures = false
max-time = 2000

[[scenario]]
name = "slow"
routes = [["r11", "r15"]]
speed = 0.3

[[scenario]]
name = "fast"
routes = [["r1", "r6"]]
speed = 8.0
fcd = "none"

[criteria]
reached_destination = true
"""


def _holder_of(file: Path) -> int | None:
    """The pid of a process with `file` open (Linux /proc)."""
    target = str(file)
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for fd in (proc / "fd").iterdir():
                if os.readlink(fd) == target:
                    return int(proc.name)
        except OSError:
            continue
    return None


def _start_sweep(spec: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sumo_crossroads.cli", "sweep", str(spec), "--out", str(out),
                             "--workers", "1", "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_run_process(proc: subprocess.Popen, run_dir: Path) -> int:
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and proc.poll() is None:
        pid = _holder_of(run_dir / "fcd.xml")
        if pid is not None:
            return pid
        time.sleep(0.02)
    raise AssertionError(f"no process wrote {run_dir / 'fcd.xml'}")


def _finish(proc: subprocess.Popen) -> tuple[bytes, bytes]:
    try:
        return proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not Path("/proc/self/fd").exists(), reason="finds the run's process through /proc")
def test_a_crashed_run_is_an_error_and_the_sweep_goes_on(tmp_path):
    spec, out = tmp_path / "crash.toml", tmp_path / "out"
    spec.write_text(CRASH_SPEC)
    slow, fast = (t.run_id for t in load_spec(spec).tasks())
    proc = _start_sweep(spec, out)
    try:
        pid = _wait_for_run_process(proc, out / "runs" / slow)
        assert pid != proc.pid
        os.kill(pid, signal.SIGSEGV)
    finally:
        stdout, stderr = _finish(proc)
    assert proc.returncode == 1, stderr.decode()
    assert b"Traceback" not in stderr
    records = {r["id"]: r for r in _records(out)}
    assert records[slow]["status"] == "error" and "SIGSEGV" in records[slow]["error"]
    assert records[fast]["status"] == "passed"
    errors = [c for c in ET.parse(out / "junit.xml").getroot().iter("testcase") if c.find("error") is not None]
    assert [c.get("name") for c in errors] == [slow] and "SIGSEGV" in errors[0].find("error").get("message")
    assert f"ERROR  {slow}" in stdout.decode()


@pytest.mark.skipif(not Path("/proc/self/fd").exists(), reason="finds the run's process through /proc")
@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_stops_the_workers_keeps_finished_results_and_exits_130(tmp_path, signum, status):
    spec, out = tmp_path / "interrupt.toml", tmp_path / "out"
    slow_part, fast_part = CRASH_SPEC.split("[criteria]")[0].split("[[scenario]]")[1:]
    spec.write_text(CRASH_SPEC.split("[[scenario]]")[0] + "[[scenario]]" + fast_part + "[[scenario]]" + slow_part
                    + "[criteria]" + CRASH_SPEC.split("[criteria]")[1])  # the fast run first
    fast, slow = (t.run_id for t in load_spec(spec).tasks())
    assert fast.startswith("fast__") and slow.startswith("slow__")
    proc = _start_sweep(spec, out)
    try:
        pid = _wait_for_run_process(proc, out / "runs" / slow)
        assert (out / "runs" / fast / "record.json").exists()
        proc.send_signal(signum)
        _stdout, stderr = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, stderr.decode()
    assert b"Traceback" not in stderr and b"interrupted" in stderr
    assert [r["id"] for r in _records(out)] == [fast]  # the finished run kept, the interrupted one not recorded
    assert not (out / "runs" / slow / "record.json").exists()
    deadline = time.monotonic() + 10.0
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


# ---- bad input: one error line, exit 2, nothing written ----

BASE = """
[[scenario]]
name = "fig1"
routes = [["r11", "r15"]]
"""


@pytest.mark.parametrize("text, words", [
    ("[defaults]\nspeed = 3\n[oops]\n" + BASE, ["oops"]),
    ("[defaults]\nsped = 3\n" + BASE, ["sped"]),
    ("[defaults]\nspeed = \"fast\"\n" + BASE, ["speed"]),
    ("[defaults]\nspeed = -1\n" + BASE, ["speed"]),
    ("[defaults]\nmodel = \"tricycle\"\n" + BASE, ["model"]),
    (BASE + "[criteria]\nno_such_metric = { max = 1 }\n", ["no_such_metric"]),
    (BASE + "[criteria]\nsteps = { below = 1 }\n", ["steps"]),
    (BASE + "[criteria]\nroute = { max = 1 }\n", ["route", "not a number"]),
    (BASE + "[matrix]\n", ["matrix", "empty"]),
    (BASE + "[matrix]\nseed = []\n", ["seed"]),
    (BASE + "[matrix]\nseed = [1, 2]\n[defaults]\nseed = 3\n", ["seed"]),
    ("[[scenario]]\nname = \"x\"\nnet = \"missing.net.xml\"\nroutes = [[\"a\", \"b\"]]\n", ["missing.net.xml"]),
    ("[[scenario]]\nname = \"x\"\nsumocfg = \"a.sumocfg\"\nroutes = [[\"a\", \"b\"]]\n", ["sumocfg"]),
    ("[[scenario]]\nname = \"x\"\nroutes = [[\"r11\", \"r1x\"]]\n", ["r1x"]),
    ("[[scenario]]\nname = \"x\"\nroutes = { random = 0, seed = 1 }\n", ["random"]),
    ("[[scenario]]\nname = \"x y\"\nroutes = [[\"r11\", \"r15\"]]\n", ["name"]),
    (BASE + BASE, ["twice"]),
    ("[defaults\n", ["TOML"]),
    ("[defaults]\n", ["scenario"]),
], ids=["table", "option", "type", "value", "model", "metric", "rule", "not-a-number", "empty-matrix", "empty-values",
        "matrix-and-defaults", "missing-net", "sumocfg-without-net", "road", "random", "name", "duplicate", "toml", "no-scenario"])
def test_a_bad_spec_is_one_error_line_before_any_run(tmp_path, capsys, text, words):
    spec, out = tmp_path / "bad.toml", tmp_path / "out"
    if "sumocfg" in text:
        (tmp_path / "a.sumocfg").write_text("<configuration/>")
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert all(w in line for w in words), line
    assert not out.exists()


def test_criteria_are_checked_against_the_metrics_dataclass(tmp_path):
    """min_ttc_s (issue "Your own SUMO scenario") is a criterion because RunMetrics has it."""
    assert "min_ttc_s" in {f.name for f in fields(RunMetrics)}
    (tmp_path / "s.toml").write_text(BASE + "[criteria]\nmin_ttc_s = { min = 1.0 }\n")
    assert load_spec(tmp_path / "s.toml").criteria[0].metric == "min_ttc_s"


@pytest.mark.parametrize("option", [["--shard", "3/2"], ["--shard", "x"], ["--workers", "0"]])
def test_bad_options_are_one_error_line(tmp_path, capsys, option):
    spec, out = tmp_path / "s.toml", tmp_path / "out"
    spec.write_text(BASE)
    try:
        code = main(["sweep", str(spec), "--out", str(out), *option])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("tty", [True, False], ids=["terminal", "pipe"])
def test_progress_bar_only_on_a_terminal(tmp_path, tty):
    import pty

    spec, out = tmp_path / "s.toml", tmp_path / "out"
    spec.write_text('[defaults]\nspeed = 8.0\nfigures = false\nfcd = "none"\n' + BASE)
    if tty:
        master, slave = pty.openpty()
        proc = subprocess.Popen([sys.executable, "-m", "sumo_crossroads.cli", "sweep", str(spec), "--out", str(out),
                                 "--workers", "1", "--no-plots"], stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        os.close(master)
        err = b"".join(chunks).decode()
        proc.wait(timeout=60)
    else:
        proc = subprocess.run([sys.executable, "-m", "sumo_crossroads.cli", "sweep", str(spec), "--out", str(out),
                               "--workers", "1", "--no-plots"], capture_output=True, timeout=60)
        err = proc.stderr.decode()
    assert proc.returncode == 0, err
    assert ("1/1 runs, 0 failed, 0 errors" in err) is tty
    assert ("0/1 runs" in err) is tty

"""Fault injection on real SUMO: signals in every phase of a run (to the process and to its
group, libsumo and traci), a full disk, a read-only and a vanished run directory, two runs on one
directory, devices and symlinks as output paths, paths with commas, bad input, limits.

The invariant after any signal: exit status 130 (SIGINT) or 143 (SIGTERM), no SUMO, randomTrips
or duarouter process left, no temporary file in the run directory, and either the earlier run's
outputs untouched (the signal came before SUMO had started) or metrics.json saying
"interrupted": true beside complete, well-formed fcd.xml and collisions.xml."""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import signal
import stat
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from sumo_crossroads.cli import main
from sumo_crossroads.errors import ControlError, OutputError, SimulationError
from sumo_crossroads.fileio import DirLock, write_atomic
from sumo_crossroads.network import fig1_net_path

EARLIER = {"metrics.json": '{"earlier": true}\n', "fcd.xml": "<fcd-export earlier/>\n",
           "plan.json": "{}\n", "trajectory.csv": "t\n0\n"}


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    return lines[0]


def _error_line(err: str) -> str:
    """The one `error:` line of a run's stderr (SUMO may have printed warnings before it)."""
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _earlier_run(out: Path) -> dict[str, str]:
    out.mkdir(parents=True, exist_ok=True)
    for name, text in EARLIER.items():
        (out / name).write_text(text)
    return dict(EARLIER)


def _contents(out: Path) -> dict[str, str]:
    return {f.name: f.read_text() for f in out.iterdir() if f.name in EARLIER}


def _temp_files(out: Path) -> list[str]:
    if not out.exists():
        return []
    return [f.name for f in out.iterdir() if f.name.startswith(".sumo-crossroads") or f.suffix in (".tmp", ".part")]


def _processes_mentioning(text: str) -> list[str]:
    """Command lines of live processes naming `text` (SUMO's output paths, randomTrips' net)."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/stat") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmd and state != "Z":
            found.append(f"{pid} {cmd}")
    return found


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "sumo_crossroads", *args]


def _wait_for(predicate, timeout_s: float, proc: subprocess.Popen | None = None, poll_s: float = 0.002) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc is not None and proc.poll() is not None:
            return False
        time.sleep(poll_s)
    return False


@pytest.fixture
def net_copy(tmp_path) -> Path:
    """The Fig. 1 network under tmp_path, so that every process of a test names tmp_path."""
    net = tmp_path / "net" / "fig1.net.xml"
    net.parent.mkdir()
    shutil.copy(fig1_net_path(), net)
    return net


# ---------------------------------------------------------------------------------------------
# signals in every phase


def _in_traffic(out: Path) -> bool:
    return any(f.name.startswith(".sumo-crossroads-traffic-") for f in out.glob(".sumo-crossroads-run-*/*"))


def _sumo_starting(out: Path) -> bool:
    return any((f / "background.rou.xml").exists() for f in out.glob(".sumo-crossroads-run-*"))


def _driving(out: Path) -> bool:
    plan = out / "plan.json"
    try:  # the run replaces the earlier run's files meanwhile: any of them may vanish between two looks
        return json.loads(plan.read_text() or "{}") != {} and (out / "fcd.xml").stat().st_size > 2000
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def _writing(out: Path) -> bool:
    return any(out.glob(".sumo-crossroads-figures-*"))


PHASES = {"traffic": _in_traffic, "startup": _sumo_starting, "loop": _driving, "writing": _writing}
# (phase, backend, signal, to the process group): each backend sees both signals sent both ways
CASES = [
    ("traffic", "libsumo", signal.SIGINT, False), ("traffic", "traci", signal.SIGTERM, True),
    ("startup", "libsumo", signal.SIGTERM, True), ("startup", "traci", signal.SIGINT, False),
    ("loop", "libsumo", signal.SIGINT, True), ("loop", "traci", signal.SIGTERM, False),
    ("writing", "libsumo", signal.SIGTERM, False), ("writing", "traci", signal.SIGINT, True),
]


def _interrupt_run(tmp_path: Path, net: Path, backend: str, sig: int, group: bool, when=None,
                   delay_s: float = 0.0, speed: str = "3", traffic: str = "100",
                   ) -> tuple[subprocess.CompletedProcess, Path, bool]:
    """Start `run` into a directory holding an earlier run, send `sig` delay_s after `when(out)`
    holds (after the start without `when`), and return the finished process, the run directory
    and whether the signal was sent."""
    out = tmp_path / "run"
    _earlier_run(out)
    args = ["run", "r11", "r15", "--net", str(net), "--out", str(out), "--traffic", traffic, "--quiet",
            "--speed", speed]
    if backend == "traci":
        args.append("--traci")
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        sent = when is None or _wait_for(lambda: when(out), 60.0, proc)
        time.sleep(delay_s)
        sent = sent and proc.poll() is None
        if sent:
            if group:
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # a hang is a failure: do not leave it behind
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), out, sent


def _assert_clean_interrupt(result, out: Path, sig: int, tmp_path: Path) -> str:
    """The invariant of the module doc; returns "untouched" or "interrupted" (which case held)."""
    assert result.returncode == 128 + sig, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    assert _wait_for(lambda: not _processes_mentioning(str(tmp_path)), 5.0), _processes_mentioning(str(tmp_path))
    assert _temp_files(out) == []
    metrics = json.loads((out / "metrics.json").read_text())
    if metrics == {"earlier": True}:
        assert _contents(out) == EARLIER
        return "untouched"
    assert metrics["interrupted"] is True
    for name in ("fcd.xml", "collisions.xml"):
        ET.parse(out / name)  # closed and well-formed
    return "interrupted"


@pytest.mark.parametrize("phase, backend, sig, group", CASES,
                         ids=[f"{p}-{b}-{signal.Signals(s).name}-{'group' if g else 'process'}" for p, b, s, g in CASES])
def test_a_signal_in_any_phase_leaves_sumo_closed_and_outputs_whole(tmp_path, net_copy, phase, backend, sig, group):
    result, out, sent = _interrupt_run(tmp_path, net_copy, backend, sig, group, PHASES[phase],
                                       traffic="300" if phase == "traffic" else "100")
    assert sent, f"the run ended before the {phase} phase was seen: {result.stderr}"
    case = _assert_clean_interrupt(result, out, sig, tmp_path)
    if phase == "traffic":
        assert case == "untouched"  # the run had not started: the earlier one is whole
    assert ("before the run started" in result.stderr) == (case == "untouched"), result.stderr
    if phase in ("loop", "writing"):
        assert case == "interrupted"


def _stress(tmp_path: Path, net: Path, tries: int) -> list[str]:
    """`tries` traci runs, SIGINT and SIGTERM alternating, to the process and to its group in
    turn; three of four at a random moment of the stepping loop (the signal lands in a traci
    socket read or in an OSQP solve), every fourth at a random moment from the start."""
    rng = random.Random(14)
    cases = []
    for i in range(tries):
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        group = (i // 2) % 2 == 1
        work = tmp_path / f"try{i}"
        work.mkdir()
        in_loop = i % 4 != 3
        result, out, sent = _interrupt_run(work, net, "traci", sig, group, _driving if in_loop else None,
                                           delay_s=rng.uniform(0.0, 2.0) if in_loop else rng.uniform(0.5, 4.0),
                                           speed="0.5")
        assert sent, result.stderr
        cases.append(_assert_clean_interrupt(result, out, sig, work))
    return cases


@pytest.mark.slow
def test_stress_sigint_and_sigterm_under_traci_hold_20_of_20(tmp_path, net_copy):
    cases = _stress(tmp_path, net_copy, 20)
    assert len(cases) == 20 and cases.count("interrupted") >= 15


# ---------------------------------------------------------------------------------------------
# output targets: devices, symlinks, directories


def _device(path: Path) -> Path:
    try:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 7))  # a second /dev/full
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot create a device node here: {exc}")
    return path


def test_plan_out_refuses_a_device_a_symlink_and_a_directory(tmp_path, capsys):
    dev = _device(tmp_path / "full")
    target = tmp_path / "target.json"
    target.write_text("keep")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    folder = tmp_path / "folder"
    folder.mkdir()
    for path, words in ((dev, "not a regular file"), (link, "symlink"), (folder, "directory")):
        assert main(["plan", "r11", "r15", "--out", str(path)]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert str(path) in line and words in line
    assert stat.S_ISCHR(os.lstat(dev).st_mode) and link.is_symlink() and target.read_text() == "keep"
    assert folder.is_dir() and not list(folder.iterdir())
    assert sorted(f.name for f in tmp_path.iterdir()) == ["folder", "full", "link.json", "target.json"]


def test_network_build_refuses_a_symlink_target_before_building(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere.xml"
    elsewhere.write_text("keep")
    out = tmp_path / "net"
    out.mkdir()
    (out / "fig1.net.xml").symlink_to(elsewhere)
    assert main(["network", "fig1", "--out", str(out)]) == 2
    assert "fig1.net.xml is a symlink" in _one_error_line(capsys.readouterr().err)
    assert elsewhere.read_text() == "keep" and [f.name for f in out.iterdir()] == ["fig1.net.xml"]


def test_run_refuses_a_symlink_or_device_among_its_outputs_before_touching_anything(tmp_path, capsys):
    out = tmp_path / "run"
    earlier = _earlier_run(out)
    elsewhere = tmp_path / "elsewhere.xml"
    elsewhere.write_text("keep")
    (out / "collisions.xml").symlink_to(elsewhere)
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet"]) == 2
    assert "collisions.xml is a symlink" in _one_error_line(capsys.readouterr().err)
    assert _contents(out) == earlier and elsewhere.read_text() == "keep" and _temp_files(out) == []
    (out / "collisions.xml").unlink()
    _device(out / "sumo.log")
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet"]) == 2
    assert "sumo.log is not a regular file" in _one_error_line(capsys.readouterr().err)
    assert stat.S_ISCHR(os.lstat(out / "sumo.log").st_mode) and _contents(out) == earlier


def test_write_atomic_removes_its_temporary_file_on_any_error(tmp_path):
    def boom(tmp):
        Path(tmp).write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomic(tmp_path / "a.json", boom)
    with pytest.raises(OutputError, match="does not exist"):
        write_atomic(tmp_path / "missing" / "a.json", "x")
    assert list(tmp_path.iterdir()) == []
    write_atomic(tmp_path / "a.json", "done")
    assert (tmp_path / "a.json").read_text() == "done" and len(list(tmp_path.iterdir())) == 1


# ---------------------------------------------------------------------------------------------
# file systems: full, read-only, vanished


@pytest.fixture
def tiny_fs(tmp_path):
    """A mounted tmpfs of 700 KiB (skipped where the test cannot mount one)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if not shutil.which("mount") or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=700k", "tmpfs", str(mnt)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(_cli(*args), capture_output=True, text=True, timeout=timeout)


def test_a_full_disk_is_an_error_naming_the_file_not_a_truncated_output(tiny_fs):
    out = tiny_fs / "run"
    result = _run_cli("run", "r11", "r15", "--out", str(out), "--quiet", "--fcd", "all", "--traffic", "100")
    assert result.returncode == 2, result.stderr
    line = _error_line(result.stderr)
    assert str(out) in line and ("No space left" in line or "incomplete" in line), line
    assert _temp_files(out) == []
    assert not _processes_mentioning(str(out))


def test_plan_out_on_a_full_disk_names_the_file_and_leaves_nothing(tiny_fs, capsys):
    target = tiny_fs / "plan.json"
    assert main(["plan", "r11", "r15", "--out", str(target), "--ds", "0.01"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert str(target) in line and "No space left" in line
    assert list(tiny_fs.iterdir()) == []


def test_a_read_only_run_directory_is_an_error_and_keeps_the_earlier_run(tiny_fs):
    out = tiny_fs / "run"
    earlier = _earlier_run(out)
    done = subprocess.run(["mount", "-o", "remount,ro", str(tiny_fs)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot remount read-only: {done.stderr.decode().strip()}")
    result = _run_cli("run", "r11", "r15", "--out", str(out), "--quiet")
    assert result.returncode == 2
    line = _error_line(result.stderr)
    assert str(out) in line and ("not writable" in line or "Read-only" in line), line
    assert _contents(out) == earlier


def test_a_run_directory_vanishing_mid_run_is_an_error_and_sumo_is_closed(tmp_path, net_copy):
    out = tmp_path / "run"
    proc = subprocess.Popen(_cli("run", "r11", "r15", "--net", str(net_copy), "--out", str(out), "--quiet",
                                 "--traci"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert _wait_for(lambda: (out / "plan.json").exists(), 60, proc)
        shutil.rmtree(out)
        _stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 2, stderr
    assert str(out) in _error_line(stderr)
    assert not _processes_mentioning(str(tmp_path))


# ---------------------------------------------------------------------------------------------
# two runs, one directory


def test_a_second_run_into_a_directory_in_use_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "run"
    first = subprocess.Popen(_cli("run", "r11", "r15", "--out", str(out), "--quiet", "--no-figures",
                                  "--traffic", "100"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: (out / DirLock.NAME).exists(), 60, first)
        assert main(["run", "r11", "r15", "--out", str(out), "--quiet"]) == 2
        assert "in use by another run" in _one_error_line(capsys.readouterr().err)
        assert first.wait(120) == 0, first.stderr.read()
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached_destination"] and m["parameters"]["traffic"] == 100
    ET.parse(out / "fcd.xml")
    assert _temp_files(out) == []
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet", "--no-figures"]) == 0  # the lock is gone


def test_dir_lock_is_exclusive_and_leaves_no_file(tmp_path):
    with DirLock(tmp_path):
        with pytest.raises(OutputError, match="in use"):
            DirLock(tmp_path).acquire()
    assert list(tmp_path.iterdir()) == []
    with DirLock(tmp_path):
        pass


# ---------------------------------------------------------------------------------------------
# paths, bad input, limits


def test_commas_spaces_and_non_ascii_in_the_net_and_run_paths_work(tmp_path):
    net = tmp_path / "n,et 1" / "fig 1,ä.net.xml"
    net.parent.mkdir()
    shutil.copy(fig1_net_path(), net)
    out = tmp_path / "o,ut" / "rün, 2"
    assert main(["run", "r11", "r15", "--net", str(net), "--out", str(out), "--traffic", "30", "--quiet",
                 "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached_destination"] and (out / "background.rou.xml").stat().st_size > 100
    ET.parse(out / "fcd.xml")
    out2 = tmp_path / "o,ut" / "plan, 3.json"
    assert main(["plan", "r11", "r15", "--net", str(net), "--out", str(out2)]) == 0
    assert json.loads(out2.read_text())


def test_a_late_sumo_error_keeps_the_earlier_run_and_passes_sumos_whole_message(tmp_path, capsys):
    out = tmp_path / "run"
    earlier = _earlier_run(out)
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet", "--traffic", "20", "--seed", "99999999999"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "seed" in line and "is not a valid integer" in line  # the reason, not only "While processing"
    assert _contents(out) == earlier and _temp_files(out) == []
    assert sorted(f.name for f in out.iterdir()) == sorted(EARLIER)


def test_a_failed_run_leaves_no_empty_run_directory(tmp_path, capsys):
    out = tmp_path / "new" / "run"
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet", "--seed", "99999999999"]) == 2
    _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "new").exists()


def test_background_vehicles_are_limited(tmp_path, capsys):
    assert main(["run", "r11", "r15", "--out", str(tmp_path / "a"), "--traffic", "10000000"]) == 2
    assert "at most 100,000" in _one_error_line(capsys.readouterr().err)
    assert main(["run", "r11", "r15", "--out", str(tmp_path / "b"), "--traffic", "5000"]) == 2
    assert "do not fit" in _one_error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_the_controller_refuses_a_non_finite_state():
    from sumo_crossroads.control import MpcController, MpcParams, VehicleParams
    from sumo_crossroads.geometry import Path as GPath, Pose

    ctl = MpcController(GPath.line(Pose(0.0, 0.0, 0.0), 30.0), VehicleParams(), MpcParams(), "paper")
    assert math.isfinite(ctl.step((0.0, 0.1, 0.0), 0.0, 3.0))
    for state, s, v in (((math.nan, 0.0, 0.0), 1.0, 3.0), ((0.0, 0.0, math.inf), 1.0, 3.0),
                        ((0.0, 0.0, 0.0), math.nan, 3.0), ((0.0, 0.0, 0.0), 1.0, math.nan),
                        ((0.0, 0.0, 0.0), 1.0, math.inf)):
        with pytest.raises(ControlError, match="non-finite"):
            ctl.step(state, s, v)


def test_a_second_libsumo_simulation_in_one_process_is_refused(tmp_path):
    from sumo_crossroads.sim.sumo import close_sumo, start_sumo, sumo_command

    sim = start_sumo(sumo_command(fig1_net_path(), tmp_path))
    try:
        for _ in range(10):
            sim.simulationStep()
        with pytest.raises(SimulationError, match="already open"):
            start_sumo(sumo_command(fig1_net_path(), tmp_path))
        sim.simulationStep()
        assert sim.simulation.getTime() == pytest.approx(0.55)  # the first simulation runs on
    finally:
        close_sumo(sim)
    close_sumo(start_sumo(sumo_command(fig1_net_path(), tmp_path)))  # closed: a new one may start

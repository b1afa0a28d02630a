"""`sumo-crossroads run` and `sumo-crossroads demo` on real SUMO: outputs, exit statuses, one-line
errors without half-written outputs, and Ctrl-C in a subprocess."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sumo_crossroads.cli import main
from sumo_crossroads.network import load_network


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "Traceback" not in err
    return lines[0]


def _exit_code(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse usage errors
        return exc.code


def test_run_writes_the_outputs_and_succeeds(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "r11->r15" in captured.out and str(out) in captured.out
    for name in ("metrics.json", "trajectory.csv", "plan.json", "fcd.xml", "collisions.xml",
                 "fig11_paths.png", "fig12_lateral_error.png", "fig13_heading.png", "fig14_curvature.png"):
        assert (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached_destination"] and m["collisions_ego"] == 0
    assert not [f for f in out.iterdir() if f.name.endswith(".tmp")]


def test_unknown_road_suggests_close_names(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "r1x", "r15", "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "r1x" in line and "r1" in line.replace("r1x", "")
    assert not out.exists()


def test_no_route_is_an_error(tmp_path, capsys):
    fig1 = load_network()
    dead_end = next(r for r in fig1.graph if fig1.graph.out_degree(r) == 0)
    out = tmp_path / "run"
    assert main(["run", dead_end, "r15", "--out", str(out)]) == 2
    assert "route" in _one_error_line(capsys).lower()
    assert not out.exists()


@pytest.mark.parametrize("option", [["--traffic", "-5"], ["--speed", "-1"], ["--speed", "0"], ["--traffic", "many"]])
def test_bad_numbers_are_usage_errors(tmp_path, capsys, option):
    out = tmp_path / "run"
    assert _exit_code(["run", "r11", "r15", "--out", str(out), *option]) == 2
    _one_error_line(capsys)
    assert not out.exists()


def test_unwritable_out_writes_nothing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", "r11", "r15", "--out", str(blocker / "run")]) == 2
    _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"] and blocker.read_text() == "x"


@pytest.mark.parametrize("content", [None, "<net><edge id='r1'", "not xml"], ids=["missing", "truncated", "garbage"])
def test_bad_net_file(tmp_path, capsys, content):
    net = tmp_path / "bad.net.xml"
    if content is not None:
        net.write_text(content)
    out = tmp_path / "run"
    assert main(["run", "r11", "r15", "--net", str(net), "--out", str(out)]) == 2
    _one_error_line(capsys)
    assert not out.exists()


def test_demo_writes_the_papers_figures_and_both_runs(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--traffic", "30", "--quiet"]) == 0
    for name in ("fig1_map.png", "fig2_digraph_r15.png", "fig8_paths.png", "fig9_curvature.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG", name
    for run, traffic in (("r11-r15", 0), ("r11-r15-traffic", 30)):
        m = json.loads((out / run / "metrics.json").read_text())
        assert m["reached_destination"] and m["parameters"]["traffic"] == traffic
        assert (out / run / "trajectory.csv").stat().st_size > 0
    assert (out / "r11-r15-traffic" / "background.rou.xml").exists()
    lines = capsys.readouterr().out.splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("run "))
    assert "arrived" in lines[header] and "max|e| m" in lines[header]
    rows = [ln.split() for ln in lines[header + 1: header + 3]]
    assert [r[0] for r in rows] == ["alone", "traffic"]
    assert [r[2] for r in rows] == ["True", "True"]


def test_ctrl_c_keeps_the_outputs_and_exits_130(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        # (at 0.1 m/s SUMO counts the ego as halting, and the run would end as stuck after its
        # teleport time, 300 s, about a second on an idle machine: teleporting is off)
        [sys.executable, "-m", "sumo_crossroads.cli", "run", "r11", "r15", "--out", str(out), "--speed", "0.1",
         "--no-figures", "--quiet", "--sumo-args", "--time-to-teleport -1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 60.0
        while not (out / "fcd.xml").exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(0.5)  # SUMO is running: let the ego drive a little
        assert proc.poll() is None, "the run ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        _stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr.decode()
    assert b"Traceback" not in stderr and b"interrupted" in stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["reached_destination"] is False
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) > 2 and rows[0].startswith("t,x,y")


def test_actuator_mpc_needs_the_actuator_and_tracks_it(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "r11", "r15", "--out", str(out), "--actuator-mpc"]) == 2
    assert "--actuator" in _one_error_line(capsys)
    assert not out.exists()
    assert main(["run", "r11", "r15", "--out", str(out), "--quiet", "--no-figures", "--fcd", "none",
                 "--model", "bicycle", "--actuator", "--actuator-mpc"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["parameters"]["mpc"]["actuator"] == m["parameters"]["actuator"] is not None
    assert m["reached_destination"] and m["max_abs_lateral_error_m"] <= 0.4

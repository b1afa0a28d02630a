"""The user's own SUMO scenario on real SUMO: a netgenerate grid with fringe edges, randomTrips
demand and a .sumocfg at step length 1.0, built here; `run -c` with --take-over and with FROM
TO --depart, route and additional files appended, --sumo-args passed through, SUMO's tripinfo,
statistics and SSM outputs in the run directory and metrics.json, bad input as one error line."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import sumolib

from sumo_crossroads.cli import main
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.ego import _time_to_teleport
from sumo_crossroads.sim.sumo import close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import sumo_tool
from sumo_crossroads.sweep.spec import SpecError, load_spec, run_config

from test_cli_run import _exit_code, _one_error_line
from test_sim_scenario import PAPER_MAX_ERROR_M, read_trajectory

STEP = 1.0


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    """A 3x3 grid of two-lane roads with fringe edges, 20 randomTrips vehicles over 60 s and a
    config (in its own folder, its paths relative to it) with step length 1.0."""
    root = tmp_path_factory.mktemp("user-scenario")
    (folder := root / "scn").mkdir()
    subprocess.run([sumolib.checkBinary("netgenerate"), "--grid", "--grid.number", "3", "--grid.length", "100",
                    "--grid.attach-length", "100", "-L", "2", "-o", str(folder / "grid.net.xml")],
                   check=True, capture_output=True)
    subprocess.run([sys.executable, str(sumo_tool("randomTrips.py")), "-n", str(folder / "grid.net.xml"),
                    "-r", str(folder / "demand.rou.xml"), "-o", str(folder / "trips.xml"), "--fringe-factor", "max",
                    "-b", "0", "-e", "60", "-p", "3", "--seed", "7"], check=True, capture_output=True, cwd=folder)
    (folder / "scn.sumocfg").write_text(
        '<configuration>\n  <input>\n    <net-file value="grid.net.xml"/>\n'
        '    <route-files value="demand.rou.xml"/>\n  </input>\n'
        f'  <time>\n    <step-length value="{STEP}"/>\n  </time>\n</configuration>\n')
    return folder


def demand(file: Path) -> dict[str, tuple[float, list[str]]]:
    """{vehicle id: (depart, route edges)} of a route file of vehicles with their routes inline."""
    out = {}
    for v in ET.parse(file).getroot().iter("vehicle"):
        out[v.get("id")] = (float(v.get("depart")), v.find("route").get("edges").split())
    return out


def trips(run_dir: Path) -> dict[str, dict]:
    return {t.get("id"): t.attrib for t in ET.parse(run_dir / "tripinfo.xml").getroot().iter("tripinfo")}


def assert_arrived_and_tracked(run_dir: Path) -> dict:
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["reached_destination"] and m["collisions_ego"] == 0
    assert m["max_abs_lateral_error_m"] <= PAPER_MAX_ERROR_M
    tr = read_trajectory(run_dir / "trajectory.csv")
    assert np.allclose(np.diff(tr["t"]), STEP)  # the config's step length
    assert m["step_length_s"] == STEP
    ssm = ET.parse(run_dir / "ssm.xml").getroot()
    assert m["ssm_conflicts"] == len(ssm.findall("conflict"))
    for key in ("min_ttc_s", "max_drac_mps2", "min_pet_s"):
        assert key in m and (m[key] is None or m[key] >= 0)
    assert (m["min_ttc_s"] is None) == (m["ssm_conflicts"] == 0 or not any(
        c.find("minTTC").get("value") != "NA" for c in ssm.iter("conflict")))
    stats = ET.parse(run_dir / "statistics.xml").getroot()
    assert stats.find("vehicles") is not None
    assert m["sumo_teleports"] == int(stats.find("teleports").get("total"))
    return m


def _long_trip(routes: dict) -> str:
    """A vehicle departing after 5 s with at least 4 edges (through two junctions or more)."""
    return next(v for v, (t, edges) in sorted(routes.items(), key=lambda kv: kv[1][0]) if t >= 5 and len(edges) >= 4)


def test_take_over_drives_the_vehicles_route_from_its_depart_time(scenario, tmp_path, capsys):
    routes = demand(scenario / "demand.rou.xml")
    veh = _long_trip(routes)
    out = tmp_path / "take"
    assert main(["run", "-c", str(scenario / "scn.sumocfg"), "--take-over", veh, "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    m = assert_arrived_and_tracked(out)
    depart, edges = routes[veh]
    assert m["route"] == edges and m["origin"] == edges[0] and m["destination"] == edges[-1]
    done = trips(out)
    assert veh not in done  # not inserted: the ego took its place
    assert float(done["ego"]["depart"]) == pytest.approx(depart, abs=STEP + 1e-9)
    assert set(done) == (set(routes) - {veh}) | {"ego"}  # every vehicle of the demand, the ego included
    assert m["parameters"]["traffic"] == 0  # no random trips on top of the user's demand
    assert veh not in demand(out / "demand.rou.xml")


def test_from_to_with_depart_20_among_the_users_demand(scenario, tmp_path, capsys):
    routes = demand(scenario / "demand.rou.xml")
    first, last = routes[_long_trip(routes)][1][0], routes[_long_trip(routes)][1][-1]
    out = tmp_path / "depart"
    assert main(["run", first, last, "-c", str(scenario / "scn.sumocfg"), "--depart", "20", "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    assert_arrived_and_tracked(out)
    done = trips(out)
    assert float(done["ego"]["depart"]) >= 20.0
    assert set(done) == set(routes) | {"ego"}


def test_route_and_additional_files_are_appended_and_traffic_comes_on_top(scenario, tmp_path, capsys):
    routes = demand(scenario / "demand.rou.xml")
    edges = routes[_long_trip(routes)][1]
    extra = tmp_path / "extra.rou.xml"
    extra.write_text(f'<routes>\n  <vType id="slow" maxSpeed="5"/>\n  <vehicle id="mine" type="slow" depart="2">'
                     f'\n    <route edges="{" ".join(edges)}"/>\n  </vehicle>\n</routes>\n')
    poi = tmp_path / "poi.add.xml"
    poi.write_text('<additional>\n  <poi id="here" x="10" y="10" color="1,0,0"/>\n</additional>\n')
    out = tmp_path / "more"
    assert main(["run", edges[0], edges[-1], "-c", str(scenario / "scn.sumocfg"), "-r", str(extra), "-a", str(poi),
                 "--traffic", "5", "--sumo-args", "--begin 3", "--out", str(out), "--quiet", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached_destination"] and m["collisions_ego"] == 0
    done = trips(out)
    assert "mine" not in done  # departs at 2 s, before --begin 3: SUMO took the passed-through option
    assert set(routes) & set(done)  # the config's demand
    assert sum(v.startswith("bg") for v in done) >= 1  # random trips on top
    assert float(done["ego"]["depart"]) >= 3.0


@pytest.mark.parametrize(("processing", "expected"), [("", 300.0), ('<time-to-teleport value="-1"/>', None),
                                                     ('<time-to-teleport value="45"/>', 45.0)])
def test_the_configs_time_to_teleport_is_the_one_the_ego_keeps_clear_of(scenario, tmp_path, processing, expected):
    """SUMO's teleporting is the user's: their config's --time-to-teleport (else SUMO's 300 s)
    holds in the co-simulation, and it is the time the ego's run ends before."""
    cfg = tmp_path / "tt.sumocfg"
    cfg.write_text(f'<configuration>\n  <input>\n    <net-file value="{scenario / "grid.net.xml"}"/>\n  </input>\n'
                   f'  <processing>{processing}</processing>\n</configuration>\n')
    sim = start_sumo(sumo_command(scenario / "grid.net.xml", tmp_path, config=cfg, fcd="none"))
    try:
        assert _time_to_teleport(sim) == expected
    finally:
        close_sumo(sim)


def test_n_is_net_and_a_config_without_a_net_needs_one(scenario, tmp_path, capsys):
    cfg = tmp_path / "nonet.sumocfg"
    cfg.write_text(f'<configuration><input><route-files value="{scenario / "demand.rou.xml"}"/></input>'
                   '<time><step-length value="1"/></time></configuration>')
    out = tmp_path / "nonet"
    assert _exit_code(["run", "bottom0A0", "A0A1", "-c", str(cfg), "--out", str(out), "--quiet"]) == 2
    assert "net" in _one_error_line(capsys)
    assert not out.exists()
    routes = demand(scenario / "demand.rou.xml")
    edges = routes[_long_trip(routes)][1]
    assert main(["run", edges[0], edges[-1], "-c", str(cfg), "-n", str(scenario / "grid.net.xml"),
                 "--out", str(out), "--quiet", "--no-figures"]) == 0
    assert_arrived_and_tracked(out)


@pytest.mark.parametrize("argv, words", [
    (["--take-over", "no_such_vehicle"], ["no_such_vehicle"]),
    (["--take-over", "3", "--depart", "4"], ["depart"]),
    (["A0A1"], ["TO"]),
    (["-c", "missing.sumocfg", "A0A1", "A1A2"], ["missing.sumocfg"]),
    (["--sumo-args", "--no-such-option 1", "bottom0A0", "A0A1"], ["no-such-option"]),
], ids=["unknown vehicle", "take-over and depart", "no TO", "missing config", "bad SUMO option"])
def test_bad_scenario_input_is_one_error_line_and_no_outputs(scenario, tmp_path, capsys, argv, words):
    out = tmp_path / "never"
    argv = [a if a != "missing.sumocfg" else str(tmp_path / a) for a in argv]
    if "-c" not in argv:
        argv = ["-c", str(scenario / "scn.sumocfg"), *argv]
    assert _exit_code(["run", *argv, "--out", str(out), "--quiet"]) == 2
    line = _one_error_line(capsys)
    assert all(w in line for w in words), line
    assert not out.exists() or not any(out.iterdir())


def test_a_sweep_scenario_takes_a_sumocfg_relative_to_the_spec(scenario, tmp_path):
    routes = demand(scenario / "demand.rou.xml")
    edges = routes[_long_trip(routes)][1]
    spec = scenario.parent / "sweep.toml"
    spec.write_text(f'[[scenario]]\nname = "grid"\nsumocfg = "scn/scn.sumocfg"\nroutes = [["{edges[0]}", "{edges[-1]}"]]\n'
                    'route_files = ["scn/trips.xml"]\ndepart = 20\nstep-length = 0.5\n')
    tasks = load_spec(spec).tasks()
    cfg = run_config(tasks[0], tmp_path / "run")
    assert Path(cfg.sumocfg) == (scenario / "scn.sumocfg").resolve()
    assert cfg.net_path == (scenario / "grid.net.xml").resolve() and cfg.depart_s == 20 and cfg.traffic == 0
    assert cfg.route_files == (str((scenario / "trips.xml").resolve()),) and cfg.step_length_s == 0.5
    spec.write_text(spec.read_text().replace("scn/trips.xml", "scn/none.xml"))
    with pytest.raises(SpecError, match="none.xml"):
        load_spec(spec)


def test_depart_pos_starts_the_ego_that_far_along_its_road(tmp_path, capsys):
    out = tmp_path / "pos"
    assert main(["run", "r11", "r15", "--depart-pos", "30", "--step-length", "0.5", "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    p = json.loads((out / "plan.json").read_text())
    assert p["depart_pos"] == 30.0
    tr = read_trajectory(out / "trajectory.csv")
    start = np.array([p["samples"]["x"][0], p["samples"]["y"][0]])
    assert np.hypot(*(np.array([tr["x"][0], tr["y"][0]]) - start)) < 0.5  # first placement at the path's start
    m = json.loads((out / "metrics.json").read_text())
    full = plan(load_network(fig1_net_path()), "r11", "r15").path.length
    assert 25.0 < full - m["path_length_m"] < 35.0  # about 30 m less of r11 to drive
    assert m["reached_destination"]

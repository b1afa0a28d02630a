"""Starting SUMO: the command line, SUMO's own errors, restarting libsumo, errors mid-run."""

from __future__ import annotations

import os

import pytest
from test_sim_nets import build_crossroads, lane_path

from sumo_crossroads.errors import SimulationError
from sumo_crossroads.sim.ego import EgoVehicle, PathFollower
from sumo_crossroads.sim.sumo import COLLISION_FILE, FCD_FILE, close_sumo, start_sumo, sumo_command


def _opt(cmd, name):
    return cmd[cmd.index(name) + 1]


def test_command_has_the_co_simulation_options(tmp_path):
    cmd = sumo_command("n.net.xml", tmp_path, step_length=0.05, seed=7, routes=["a.rou.xml", "b.rou.xml"])
    assert float(_opt(cmd, "--step-length")) == 0.05 and _opt(cmd, "--seed") == "7"
    assert "--time-to-teleport" not in cmd  # SUMO's default, the config's or the user's own
    assert _opt(cmd, "--collision.action") == "warn"
    assert _opt(cmd, "--collision.check-junctions") == "true"
    assert _opt(cmd, "--fcd-output") == str(tmp_path / FCD_FILE)
    assert _opt(cmd, "--collision-output") == str(tmp_path / COLLISION_FILE)
    assert _opt(cmd, "--route-files") == "a.rou.xml,b.rou.xml"
    assert _opt(cmd, "--device.fcd.probability") == "0"
    assert "--device.fcd.probability" not in sumo_command("n.net.xml", tmp_path, fcd="all")
    assert "--fcd-output" not in sumo_command("n.net.xml", tmp_path, fcd="none")
    with pytest.raises(ValueError):
        sumo_command("n.net.xml", tmp_path, step_length=0.0)
    with pytest.raises(ValueError):
        sumo_command("n.net.xml", tmp_path, fcd="some")


@pytest.mark.parametrize(
    "content, words",
    [
        ("<net>garbage", "not well-formed"),  # SUMO itself would segfault on this one
        ('<net version="1.20"><edge id="x" from="a" to="b"/></net>', "Unknown from-node 'a'"),
        (None, "cannot read"),
    ],
)
def test_start_failure_carries_sumos_message(tmp_path, content, words):
    net = tmp_path / "bad.net.xml"
    if content is not None:
        net.write_text(content)
    with pytest.raises(SimulationError, match=words):
        start_sumo(sumo_command(net, tmp_path))


def test_unwritable_output_folder(tmp_path):
    net = build_crossroads(tmp_path)
    with pytest.raises(SimulationError, match="not writable"):
        start_sumo(sumo_command(net, tmp_path / "missing"))


def test_libsumo_restarts_in_one_process_and_traci_runs_beside_it(tmp_path):
    net = build_crossroads(tmp_path)
    for _ in range(2):
        sim = start_sumo(sumo_command(net, tmp_path))
        sim.simulationStep()
        assert sim.simulation.getTime() == pytest.approx(0.05)
        close_sumo(sim)
        close_sumo(sim)
    conn = start_sumo(sumo_command(net, tmp_path, fcd="none"), backend="traci")
    try:
        conn.simulationStep()
        assert conn.simulation.getTime() == pytest.approx(0.05)
    finally:
        close_sumo(conn)


def test_sumo_error_mid_run_names_the_time(tmp_path):
    net = build_crossroads(tmp_path)
    sim = start_sumo(sumo_command(net, tmp_path))
    try:
        ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0)))
        for _ in range(10):
            sim.simulationStep()
            ego.step()
        sim.vehicle.remove("ego")  # the user's own TraCI call pulls the ego away
        sim.simulationStep()
        with pytest.raises(SimulationError, match=r"t=0\.55"):
            ego.step()
    finally:
        close_sumo(sim)


def test_ego_on_an_unknown_edge_is_refused(tmp_path):
    net = build_crossroads(tmp_path)
    sim = start_sumo(sumo_command(net, tmp_path))
    try:
        with pytest.raises(SimulationError, match="refused"):
            EgoVehicle(sim, "ego", ["WC", "nope"], PathFollower(lane_path(net, ["WC", "CE"])))
    finally:
        close_sumo(sim)
    assert os.path.isfile(tmp_path / COLLISION_FILE)


def test_lost_connection_is_a_simulation_error(tmp_path):
    """SUMO going away mid-run (a closed sumo-gui window) gives SimulationError, not a traceback
    from the error handler's own calls to SUMO."""
    net = build_crossroads(tmp_path)
    conn = start_sumo(sumo_command(net, tmp_path, fcd="none"), backend="traci")
    try:
        ego = EgoVehicle(conn, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0)))
        for _ in range(5):
            conn.simulationStep()
            ego.step()
        conn._process.kill()  # what closing the GUI does to the socket
        conn._process.wait(timeout=10)
        with pytest.raises(SimulationError, match=r"SUMO connection lost at t=0\.25 s"):
            ego.step()
    finally:
        close_sumo(conn)

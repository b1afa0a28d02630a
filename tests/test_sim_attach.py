"""The one-call API on real SUMO: `attach_ego` in the user's own libsumo loop at SUMO's step
lengths, several egos, the traci backend, `simulation(...)` always closing SUMO, and an ego whose
route does not match its path refused with a SimulationError (not a crash)."""

from __future__ import annotations

import libsumo
import numpy as np
import pytest
import sumolib

import sumo_crossroads
from sumo_crossroads.errors import SimulationError
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim import EgoVehicle, MpcDriver
from sumo_crossroads.sim.lanes_along import plan_lane_track
from sumo_crossroads.sim.sumo import libsumo_running

from test_sim_scenario import PAPER_MAX_ERROR_M, distance_to_polyline, path_samples


def _drive(sim, egos, max_steps):
    active = dict(egos)
    steps = 0
    while active and steps < max_steps:
        sim.simulationStep()
        steps += 1
        for vid in sorted(active):
            if not active[vid].step():
                del active[vid]
    return steps


def _assert_tracked(ego):
    tr = ego.trajectory()
    assert ego.arrived and tr["s"][-1] >= ego.plan.path.length - ego.front_offset_m - 1e-6  # front bumper at the end
    dist = distance_to_polyline(*path_samples(ego.plan), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M


def test_attach_ego_in_a_plain_libsumo_loop_at_step_0_1(tmp_path):
    libsumo.start([sumolib.checkBinary("sumo"), "-n", str(fig1_net_path()), "--step-length", "0.1",
                   "--no-step-log", "--collision-output", str(tmp_path / "col.xml")])
    try:
        ego = sumo_crossroads.attach_ego(libsumo, "me", "r11", "r15", speed=5.0)
        steps = _drive(libsumo, {"me": ego}, 20000)
        t = libsumo.simulation.getTime()
    finally:
        libsumo.close()
    _assert_tracked(ego)
    assert ego.driver.periods_per_step * ego.driver.sampling_period_s == pytest.approx(0.1)
    assert t == pytest.approx(steps * 0.1)
    assert (tmp_path / "col.xml").read_text().count("<collision ") == 0


def test_two_egos_at_sumos_default_step_with_the_context_manager():
    with sumo_crossroads.simulation(["-n", fig1_net_path(), "--no-step-log"]) as sim:
        assert sim.simulation.getDeltaT() == pytest.approx(1.0)  # SUMO's default
        egos = {"a": sumo_crossroads.attach_ego(sim, "a", "r11", "r15"),
                "b": sumo_crossroads.attach_ego(sim, "b", "r1", "r6", speed=8.0)}
        _drive(sim, egos, 3000)
    assert not libsumo_running()
    for ego in egos.values():
        _assert_tracked(ego)
    assert egos["a"].driver.periods_per_step == 20


def test_the_context_manager_closes_sumo_on_an_error():
    with pytest.raises(RuntimeError):
        with sumo_crossroads.simulation(["-n", fig1_net_path()]) as sim:
            sim.simulationStep()
            raise RuntimeError("the user's loop failed")
    assert not libsumo_running()


def test_attach_ego_over_traci():
    with sumo_crossroads.simulation(["-n", fig1_net_path(), "--step-length", "0.5"], backend="traci") as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "r11", "r15", speed=4.0)
        _drive(sim, {"ego": ego}, 3000)
    _assert_tracked(ego)


@pytest.mark.parametrize("which", ["first edge only", "another route", "without its first edge", "unknown edge"])
def test_an_ego_whose_route_does_not_match_its_path_is_refused(which):
    net = load_network(fig1_net_path())
    p, other = plan(net, "r11", "r15"), plan(net, "r1", "r6")
    route = {"first edge only": p.edges[:1], "another route": other.edges,
             "without its first edge": p.edges[1:], "unknown edge": (*p.edges[:2], "no_such_edge")}[which]
    with sumo_crossroads.simulation(["-n", fig1_net_path()]) as sim:
        for track in (None, plan_lane_track(p, net, MpcDriver(p.path).front_offset_m)):
            with pytest.raises(SimulationError, match="route"):
                EgoVehicle(sim, "ego", route, MpcDriver(p.path), lane_track=track)
            assert "ego" not in sim.vehicle.getIDList()
        sim.simulationStep()  # SUMO still runs


def test_plan_lane_changes_is_a_property_of_the_plan():
    p = plan(load_network(fig1_net_path()), "r11", "r15")
    assert p.lane_changes and all(a < b and side in (-1, 1) for a, b, side in p.lane_changes)
    assert len(p.lane_changes) == sum(m.kind == "lane_change" for m in p.maneuvers)

"""The ego's longitudinal safety and background traffic reacting to it, on real SUMO."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from test_sim_nets import build_crossroads, lane_path

from sumo_crossroads.sim.ego import EgoVehicle, PathFollower
from sumo_crossroads.sim.sumo import COLLISION_FILE, close_sumo, start_sumo, sumo_command


def collisions(run_dir):
    return [c.attrib for c in ET.parse(run_dir / COLLISION_FILE).getroot().iter("collision")]


@pytest.fixture
def crossroads_sim(tmp_path):
    """start(tls=...) -> (sim, net); SUMO is closed after the test (libsumo: one at a time)."""
    sims = []

    def start(tls=False):
        net = build_crossroads(tmp_path, tls=tls)
        sims.append(start_sumo(sumo_command(net, tmp_path, fcd="none")))
        return sims[-1], net

    yield start
    for sim in sims:
        close_sumo(sim)


def _drive(sim, egos, steps, each=None):
    for _ in range(steps):
        sim.simulationStep()
        for ego in egos:
            ego.step()
        if each is not None:
            each()


def test_ego_stops_at_red_then_goes_on_green_and_a_follower_brakes_behind_it(crossroads_sim, tmp_path):
    sim, net = crossroads_sim(tls=True)
    tls = sim.trafficlight.getIDList()[0]
    n_links = len(sim.trafficlight.getRedYellowGreenState(tls))
    sim.trafficlight.setRedYellowGreenState(tls, "r" * n_links)
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=30.0)))
    stop_line = sim.lane.getLength("WC_0")
    sim.route.add("bg_route", ["WC", "CE"])
    seen = {"bg_min_v": 1e9, "bg_leader": set(), "ego_reasons": set()}

    def watch():
        assert sim.vehicle.getLanePosition("ego") <= stop_line + 1e-6 and sim.vehicle.getLaneID("ego") == "WC_0"
        seen["ego_reasons"].add(ego.safety.reason)
        if "bg" in sim.vehicle.getIDList():
            seen["bg_min_v"] = min(seen["bg_min_v"], sim.vehicle.getSpeed("bg"))
            leader = sim.vehicle.getLeader("bg", 200.0)
            seen["bg_leader"].add(leader[0] if leader else None)

    _drive(sim, [ego], 20, watch)
    sim.vehicle.add("bg", "bg_route", depart="now", departSpeed="max")
    _drive(sim, [ego], 700, watch)
    assert ego.v == 0.0 and "light" in seen["ego_reasons"]
    assert stop_line - sim.vehicle.getLanePosition("ego") < 2.0
    assert seen["bg_leader"] == {"ego"} and seen["bg_min_v"] < 0.1
    bg_front = sim.vehicle.getLanePosition("bg")
    assert bg_front < sim.vehicle.getLanePosition("ego") - ego.body.length_m
    sim.trafficlight.setRedYellowGreenState(tls, "G" * n_links)
    _drive(sim, [ego], 300)
    assert sim.vehicle.getRoadID("ego") != "WC"
    assert ego.v == pytest.approx(ego.params.set_speed_mps)
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_ego_stops_behind_a_standing_leader(crossroads_sim, tmp_path):
    sim, net = crossroads_sim()
    sim.route.add("lead_route", ["WC", "CE"])
    sim.vehicle.add("lead", "lead_route", depart="now", departPos="60", departSpeed="0")
    sim.vehicle.setSpeedMode("lead", 0)
    sim.vehicle.setSpeed("lead", 0.0)
    sim.simulationStep()
    assert "lead" in sim.vehicle.getIDList()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0)))
    gaps = []

    def watch():
        gaps.append(sim.vehicle.getLanePosition("lead") - sim.vehicle.getLength("lead") - sim.vehicle.getLanePosition("ego"))

    _drive(sim, [ego], 700, watch)
    assert ego.v == 0.0 and ego.safety.reason == "leader"
    assert min(gaps) > 0.5
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_crossing_vehicle_waits_for_the_ego_with_priority(crossroads_sim, tmp_path):
    sim, net = crossroads_sim()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0, end_m=30.0)))
    sim.route.add("minor", ["SC", "CN"])
    lane_len = sim.lane.getLength("WC_0")
    bg_min_v, reasons, bg_added = 1e9, set(), False
    sim.simulationStep()
    while ego.step():
        sim.simulationStep()
        reasons.add(ego.safety.reason)
        to_go = lane_len - sim.vehicle.getLanePosition("ego")
        if not bg_added and to_go < 25.0:
            sim.vehicle.add("bg", "minor", depart="now", departPos="60", departSpeed="max")
            bg_added = True
        if "bg" in sim.vehicle.getIDList():
            bg_min_v = min(bg_min_v, sim.vehicle.getSpeed("bg"))
    for _ in range(400):
        sim.simulationStep()
    assert bg_added and bg_min_v < 0.5  # it waited at the line
    assert reasons == {"cruise"}  # the ego never slowed
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_ego_yields_to_a_vehicle_with_priority(crossroads_sim, tmp_path):
    sim, net = crossroads_sim()
    ego = EgoVehicle(sim, "ego", ["SC", "CN"], PathFollower(lane_path(net, ["SC", "CN"], start_m=40.0, end_m=30.0)))
    sim.route.add("major", ["WC", "CE"])
    lane_len = sim.lane.getLength("SC_0")
    bg_min_v, reasons, bg_added, steps = 1e9, [], False, 0
    sim.simulationStep()
    while ego.step() and steps < 3000:
        sim.simulationStep()
        steps += 1
        reasons.append(ego.safety.reason)
        if not bg_added and lane_len - sim.vehicle.getLanePosition("ego") < 12.0:
            sim.vehicle.add("bg", "major", depart="now", departPos="20", departSpeed="max")
            bg_added = True
        if "bg" in sim.vehicle.getIDList():
            bg_min_v = min(bg_min_v, sim.vehicle.getSpeed("bg"))
    assert ego.arrived
    assert "yield" in reasons and min(ego.trajectory()["v"]) == 0.0
    assert bg_min_v > 10.0  # the prioritised vehicle did not have to brake
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_beyond_reach_no_stop_or_follow_speed_is_below_the_cap(crossroads_sim):
    """LongitudinalSafety skips a leader, a stop line or a lane change's start `_reach_m(v_cap)` or
    more ahead: SUMO's stop and follow speeds there are never below v_cap (the decisions stay
    the same). Checked on the ego's own vehicle for the speeds it drives at and well beyond."""
    sim, net = crossroads_sim()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=30.0)))
    sim.simulationStep()
    ego.step()
    safety, vehicle, dt = ego.safety, sim.vehicle, ego.dt
    for v in [0.0, 0.05, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 13.9]:
        for v_cap in {v, v + ego.params.accel_mps2 * dt, 0.5 * v, min(3.0, v)}:
            reach = safety._reach_m(v_cap, v, dt)
            for extra in (0.0, 0.3, 7.0, 40.0):
                assert vehicle.getStopSpeed("ego", v, reach + extra) >= v_cap
                for v_leader in (0.0, 1.0, v):
                    assert vehicle.getFollowSpeed("ego", v, reach + extra, v_leader, 7.5, "") >= v_cap
    # above the step's own reach SUMO caps the stop speed: nothing is skipped
    assert safety._reach_m(v + 2.0 * ego.params.accel_mps2 * dt, v, dt) == float("inf")


def test_a_minor_road_crossing_yields_to_each_foe_only_until_its_path_is_cleared(tmp_path):
    """Crossing a four-lane priority road from the minor road, the ego clears the near lane long
    before the far side: a stream on the near lane with 10 s headways (139 m gaps at 13.89 m/s)
    leaves it room to go, without making the stream brake hard. Counting every foe as due until
    the ego had crossed the whole junction, it found no gap and ended stuck after 120 s."""
    net = build_crossroads(tmp_path, lanes=2, arm_m=200.0)
    sim = start_sumo(sumo_command(net, tmp_path, fcd="none"))
    try:
        ego = EgoVehicle(sim, "ego", ["SC", "CN"], PathFollower(lane_path(net, ["SC", "CN"], start_m=150.0, end_m=30.0)))
        sim.route.add("major", ["WC", "CE"])
        stream_until_s, k, crossed_at, stream_min_v = 150.0, 0, None, 1e9
        while ego.step() and sim.simulation.getTime() < 400.0:
            t = sim.simulation.getTime()
            if t < stream_until_s and round(t * 20) % 200 == 0:  # one every 10 s on the near lane
                sim.vehicle.add(f"m{k}", "major", depart="now", departLane="0", departSpeed="max")
                k += 1
            sim.simulationStep()
            if crossed_at is None and sim.vehicle.getLaneID("ego") == "CN_0":
                crossed_at = sim.simulation.getTime()
            for veh in sim.vehicle.getIDList():
                if veh.startswith("m") and sim.vehicle.getLanePosition(veh) > 20.0 and sim.vehicle.getLaneID(veh) != "CE_0":
                    stream_min_v = min(stream_min_v, sim.vehicle.getSpeed(veh))
    finally:
        close_sumo(sim)
    assert ego.arrived and k >= 3
    assert crossed_at is not None and crossed_at < stream_until_s  # within the stream
    assert stream_min_v > 11.0  # nobody in it had to brake hard for the ego (SUMO's slow down a little)
    assert "emergency braking" not in (tmp_path / "sumo.log").read_text()
    assert collisions(tmp_path) == []

"""Regression tests for driving on real networks: traffic without fringe edges, SUMO's insertion
check, right of way at lights, stuck detection and the ego's lane along its path; each on a small
network built here, with real SUMO."""

from __future__ import annotations

import json
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import sumolib
from netbuild import body_gap_m, drive_with_stream, plain_network, street_with_turnaround
from sumo_crossroads.sim.contact import body_corners, separation_m
from test_sim_nets import build_crossroads, lane_path

from sumo_crossroads.network import load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.control import VehicleParams
from sumo_crossroads.sim.ego import EgoVehicle, PathFollower
from sumo_crossroads.sim.lanes_along import plan_lane_track
from sumo_crossroads.sim.safety import _LANE_CHANGE_COMMIT_M, _LANE_CHANGE_STOP_INTO_M, SpeedParams
from sumo_crossroads.sim.sumo import COLLISION_FILE, close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import background_traffic, read_background


def collisions(run_dir):
    return [c.attrib for c in ET.parse(run_dir / COLLISION_FILE).getroot().iter("collision")]


@pytest.fixture
def sims():
    started = []
    yield started
    for sim in started:
        close_sumo(sim)


def _grid(tmp_path, n=4):
    net = tmp_path / "grid.net.xml"
    subprocess.run([sumolib.checkBinary("netgenerate"), "--grid", "--grid.number", str(n), "-o", str(net)],
                   check=True, capture_output=True)
    return net


def _add_standing(sim, veh_id, route_id, **where):
    """A SUMO vehicle added on route `route_id` at `where` (departLane, departPos) that stands still."""
    sim.vehicle.add(veh_id, route_id, depart="now", departSpeed="0", **where)
    sim.vehicle.setSpeedMode(veh_id, 0)
    sim.vehicle.setSpeed(veh_id, 0.0)


def test_background_traffic_on_a_network_without_fringe_edges(tmp_path):
    net = _grid(tmp_path)  # netgenerate's closed grid: every edge has an incoming and an outgoing one
    loaded = load_network(net)  # read with internal edges, which look like fringe edges
    assert not any(e.is_fringe() for e in loaded.net.getEdges(withInternal=False))
    routes = background_traffic(net, tmp_path, 20, seed=3, duration_s=20.0, sumo_net=loaded.net)
    vehicles = read_background(routes)
    assert len(vehicles) >= 15 and all(len(edges) >= 2 for _id, _t, edges in vehicles)


def test_the_ego_waits_for_sumos_insertion_gap(sims, tmp_path):
    net = build_crossroads(tmp_path)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none")))
    sim.route.add("r", ["WC", "CE"])
    _add_standing(sim, "blocker", "r", departPos="10")
    sim.simulationStep()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0)))
    for _ in range(100):  # 5 s: the blocker stands where the ego would depart
        sim.simulationStep()
        assert ego.step()
    assert not ego.departed and "ego" not in sim.vehicle.getIDList()
    sim.vehicle.setSpeed("blocker", 13.0)
    steps = 0
    while ego.step() and steps < 4000:
        sim.simulationStep()
        steps += 1
    assert ego.arrived and ego.insertion_delay_s > 5.0
    assert ego.stopped_s.get("insertion", 0.0) >= 5.0
    close_sumo(sim)
    assert collisions(tmp_path) == []


def _set_lights(sim, green_from: str):
    """Green (G) for the links from lanes of edge `green_from`, red for all others."""
    tls = sim.trafficlight.getIDList()[0]
    links = sim.trafficlight.getControlledLinks(tls)
    sim.trafficlight.setRedYellowGreenState(
        tls, "".join("G" if group and group[0][0].startswith(green_from + "_") else "r" for group in links))


def test_a_foe_waiting_at_its_red_is_not_due(sims, tmp_path):
    net = build_crossroads(tmp_path, tls=True)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none")))
    _set_lights(sim, "WC")
    sim.route.add("cross", ["SC", "CN"])
    _add_standing(sim, "foe", "cross", departPos=str(sim.lane.getLength("SC_0") - 1.0))
    sim.simulationStep()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=60.0, end_m=30.0)))
    reasons, steps = set(), 0
    while ego.step() and steps < 2000:
        sim.simulationStep()
        _set_lights(sim, "WC")
        reasons.add(ego.safety.reason)
        steps += 1
    assert ego.arrived and reasons == {"cruise"}
    assert ego.stopped_s == {}
    close_sumo(sim)
    assert collisions(tmp_path) == []


@pytest.mark.parametrize(("yellow_at_m", "stops"), [(4.4, True), (2.0, True), (1.0, False)])
def test_the_egos_decision_at_a_yellow_holds_through_the_red(sims, tmp_path, yellow_at_m, stops):
    """The light turns yellow when the ego (3 m/s, decel 3 m/s^2: 1.5 m to stop) is 4.4, 2.0 or
    1.0 m before the line, red 1 s later for 20 s. From 4.4 and 2.0 m the ego stops before the
    line and enters the junction on green; from 1.0 m it goes on, into the junction on yellow,
    without a stop. Decided anew each step, the braking brought it within 1.5 m, it took itself
    for too close and drove on, met the red, braked hard, stopped on the line, SUMO mapped its
    front onto the internal lane, and it crossed on red into the stream let go (game/DRT)."""
    net = build_crossroads(tmp_path, tls=True)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none")))
    _set_lights(sim, "WC")
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=60.0, end_m=30.0)))
    tls = sim.trafficlight.getIDList()[0]
    links = sim.trafficlight.getControlledLinks(tls)
    t_yellow, entered_on, steps = None, None, 0
    while ego.step() and steps < 2000:
        sim.simulationStep()
        steps += 1
        t = sim.simulation.getTime()
        lane = sim.vehicle.getLaneID("ego")
        if entered_on is None and lane.startswith(":"):
            entered_on = sim.trafficlight.getRedYellowGreenState(tls)[
                next(i for i, group in enumerate(links) if group and group[0][0] == "WC_0")]
        if t_yellow is None and lane == "WC_0" and sim.lane.getLength(lane) - sim.vehicle.getLanePosition("ego") <= yellow_at_m:
            t_yellow = t
        if t_yellow is None or t >= t_yellow + 21.0:
            _set_lights(sim, "WC")
        else:
            wc = "y" if t < t_yellow + 1.0 else "r"
            sim.trafficlight.setRedYellowGreenState(tls, "".join(
                wc if group and group[0][0].startswith("WC_") else "r" for group in links))
    assert t_yellow is not None and ego.arrived
    assert entered_on == ("G" if stops else "y")
    assert (ego.stopped_s.get("light", 0.0) > 15.0) == stops
    close_sumo(sim)
    assert collisions(tmp_path) == []


def _behind_a_standing_lead(sims, tmp_path, time_to_teleport: str):
    """The ego (stuck_after_s 10 s) driven behind a vehicle standing on its road, SUMO's
    --time-to-teleport as given: (sim, ego, the vehicles SUMO teleported)."""
    net = build_crossroads(tmp_path)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none",
                                               extra=("--time-to-teleport", time_to_teleport))))
    sim.route.add("r", ["WC", "CE"])
    _add_standing(sim, "lead", "r", departPos="50")
    sim.simulationStep()
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=5.0)),
                     stuck_after_s=10.0)
    teleported, steps = set(), 0
    while ego.step() and steps < 4000:
        sim.simulationStep()
        teleported.update(sim.simulation.getStartingTeleportIDList())
        steps += 1
    return sim, ego, teleported


def test_a_blocked_ego_ends_stuck_with_the_reason(sims, tmp_path):
    sim, ego, teleported = _behind_a_standing_lead(sims, tmp_path, "-1")
    assert not ego.arrived and ego.stuck is not None and ego.teleport_after_s is None and not teleported
    assert ego.stuck["reason"] == "deadlock" and ego.stuck["foe"] == "lead" and ego.stuck["since_s"] >= 10.0
    assert ego.stopped_s["leader"] > 0 and ego.stop_foes["leader"] == {"lead"}
    assert "ego" not in sim.vehicle.getIDList()
    with pytest.raises(ValueError):
        EgoVehicle(sim, "ego2", ["WC", "CE"], PathFollower(lane_path(sim.simulation.getOption("net-file"),
                                                                     ["WC", "CE"])), stuck_after_s=0.0)


def test_behind_a_standing_leader_the_ego_waits_until_sumo_teleports_it_away(sims, tmp_path):
    """Where SUMO teleports vehicles that wait too long, a gridlock ahead is SUMO's to clear: the
    ego waits behind the standing leader beyond stuck_after_s, SUMO teleports the leader, and the
    ego arrives (rand5: background traffic gridlocked at a junction, the ego queued behind it
    ended stuck, as it still does with teleporting off in the test above)."""
    sim, ego, teleported = _behind_a_standing_lead(sims, tmp_path, "30")
    assert ego.teleport_after_s == 30.0
    assert ego.arrived and ego.stuck is None, (ego.stuck, ego.state.s)
    assert teleported == {"lead"} and ego.stopped_s["leader"] > 10.0
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_sumo_never_teleports_the_ego(sims, tmp_path):
    """Held at a red light for longer than SUMO's --time-to-teleport (and at the head of its lane,
    where SUMO would teleport it), the ego's run ends as stuck 1 s before that time, although
    stuck_after_s would allow more; SUMO teleports nothing."""
    net = build_crossroads(tmp_path, tls=True)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none", extra=("--time-to-teleport", "15"))))
    _set_lights(sim, "SC")
    ego = EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(lane_path(net, ["WC", "CE"], start_m=60.0, end_m=30.0)),
                     stuck_after_s=100.0)
    teleported, steps = [], 0
    while ego.step() and steps < 4000:
        sim.simulationStep()
        _set_lights(sim, "SC")
        teleported += sim.simulation.getStartingTeleportIDList()
        steps += 1
    assert not ego.arrived and ego.stuck is not None and teleported == []
    assert ego.stuck["reason"] == "light" and ego.stuck["limit_s"] == 14.0
    assert 14.0 <= ego.stuck["since_s"] < 15.0 and ego.stopped_s["light"] >= 14.0
    assert "ego" not in sim.vehicle.getIDList()


def test_lane_track_follows_the_route_and_lies_on_its_lanes():
    network = load_network()
    p = plan(network, "r11", "r15")
    body = VehicleParams()
    track = plan_lane_track(p, network, body.front_bumper_offset_m)
    # the normal edges appear in route order, each junction's internal lanes between them
    normal = [e for e in track.edge_ids if not e.startswith(":")]
    assert [e for i, e in enumerate(normal) if i == 0 or e != normal[i - 1]] == list(p.edges)
    assert np.all(np.diff(track.s_start) > 0) and track.s_start[0] == 0.0
    # every front-bumper point lies within half a lane (plus the path's own offset) of its lane
    s = np.linspace(0.0, p.path.length - body.front_bumper_offset_m, 400)  # the front still on the route
    x, y, theta, _k = p.path.evaluate(s)
    fx, fy = x + body.front_bumper_offset_m * np.cos(theta), y + body.front_bumper_offset_m * np.sin(theta)
    for si, px, py in zip(s, fx, fy):
        lane = network.net.getLane(track.lane_ids[track.index_at(si)])
        shape = np.asarray(lane.getShape())[:, :2]
        d = min(_segment_distance(np.array([px, py]), a, b) for a, b in zip(shape[:-1], shape[1:]))
        assert d < 0.5 * lane.getWidth() + 1.0, (si, lane.getID(), d)
    # the lane position grows along each run
    for i in range(len(track.s_start)):
        inside = (track.sample_s >= track.s_start[i]) & (
            track.sample_s < (track.s_start[i + 1] if i + 1 < len(track.s_start) else np.inf))
        assert np.all(np.diff(track.sample_lane_pos[inside]) >= -1e-6)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.hypot(*(a + t * ab - p)))


def _two_lane_ego(sim, net, lane_change, track):
    path = lane_path(net, ["WC", "CE"], lane_index=0, start_m=5.0)
    return EgoVehicle(sim, "ego", ["WC", "CE"], PathFollower(path, lane_changes=(lane_change,)), lane_track=track)


def _track(sim, s_junction, s_next, target):
    """A LaneTrack (a plain value) saying the path is on WC_0, the junction, then `target`."""
    from sumo_crossroads.sim.lanes_along import LaneTrack

    via = sim.lane.getLinks("WC_0")
    internal = next(link[4] for link in via if link[0].startswith("CE_"))
    return LaneTrack(np.array([0.0, s_junction, s_next]), ("WC_0", internal, target),
                     ("WC", internal.rsplit("_", 1)[0], "CE"), (0, 0, int(target[-1])),
                     np.array([0.0, s_next, s_next + 100.0]), np.array([0.0, 0.0, 100.0]))


def _ego_before_a_lane_change(sims, tmp_path, change):
    """SUMO on a two-lane crossroads, and the ego on WC_0 with a lane change `change` (s_start,
    s_end, side) on WC itself: its target lane is the neighbour WC_1."""
    net = build_crossroads(tmp_path, lanes=2)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none")))
    s_junction = sim.lane.getLength("WC_0") - 5.0
    ego = _two_lane_ego(sim, net, change, _track(sim, s_junction, s_junction + 12.0, "CE_1"))
    ego.safety.lane_track = None  # the target is the neighbour on WC, not the track's lane
    return sim, ego


def test_a_lane_change_on_the_next_road_waits_for_its_target_lane(sims, tmp_path):
    net = build_crossroads(tmp_path, lanes=2)
    sims.append(sim := start_sumo(sumo_command(net, tmp_path, fcd="none")))
    sim.route.add("r", ["CE"])
    _add_standing(sim, "stopped", "r", departLane="1", departPos="9")
    sim.simulationStep()
    s_junction = sim.lane.getLength("WC_0") - 5.0
    s_next = s_junction + 12.0
    lane_change = (s_next + 0.5, s_next + 12.0, +1)  # starts right after the junction
    ego = _two_lane_ego(sim, net, lane_change, _track(sim, s_junction, s_next, "CE_1"))
    for _ in range(1200):
        sim.simulationStep()
        ego.step()
    # it waits at the change's start (at most _LANE_CHANGE_STOP_INTO_M into it): the lane is taken
    assert ego.state.s < lane_change[0] + _LANE_CHANGE_STOP_INTO_M and ego.v == 0.0
    assert ego.safety.reason == "gap" and ego.safety.foe == "stopped"
    assert ego.stop_foes["gap"] == {"stopped"}


def test_a_lane_change_under_way_holds_while_a_vehicle_is_beside(sims, tmp_path):
    sim, ego = _ego_before_a_lane_change(sims, tmp_path, (20.0, 35.0, +1))
    sim.simulationStep()
    ego.step()
    while ego.state.s < 20.0 + _LANE_CHANGE_COMMIT_M + 0.2:  # the change is under way (past waiting for its gap)
        sim.simulationStep()
        ego.step()
    sim.route.add("r", ["WC", "CE"])
    front = sim.vehicle.getLanePosition("ego")
    _add_standing(sim, "beside", "r", departLane="1", departPos=repr(front + 3.0))
    for _ in range(400):
        sim.simulationStep()
        ego.step()
    assert ego.v == 0.0 and ego.safety.reason == "gap" and ego.safety.foe == "beside"
    assert ego.state.s < 35.0
    sim.vehicle.setSpeed("beside", 13.0)  # it leaves: the change goes on
    for _ in range(400):
        sim.simulationStep()
        ego.step()
    assert ego.state.s > 35.0
    close_sumo(sim)
    assert collisions(tmp_path) == []


@pytest.mark.parametrize("ahead_m, waits", [(8.5, True), (14.0, False)])
def test_a_lane_change_needs_room_to_reach_its_middle_behind_the_target_lanes_leader(sims, tmp_path, ahead_m, waits):
    """A standing car on the target lane ahead: 8.5 m beyond where the ego's front is at the
    change's start is more than SUMO's secure gap (about 7 m at 3 m/s) but less than half the
    16 m change plus the minGap. The ego would stop part way, before SUMO puts it onto the target
    lane, where that lane's follower does not see it yet: it waits. 14 m ahead: it starts."""
    change = (30.0, 46.0, +1)
    sim, ego = _ego_before_a_lane_change(sims, tmp_path, change)
    sim.simulationStep()
    ego.step()
    sim.simulationStep()
    ego.step()
    front_at_start = sim.vehicle.getLanePosition("ego") + change[0] - ego.state.s
    sim.route.add("r", ["WC", "CE"])
    _add_standing(sim, "ahead", "r", departLane="1", departPos=repr(front_at_start + ahead_m + 5.0))
    for _ in range(600):
        sim.simulationStep()
        ego.step()
    if waits:
        assert ego.state.s < change[0] + _LANE_CHANGE_STOP_INTO_M and ego.v == 0.0
        assert ego.safety.reason == "gap" and ego.safety.foe == "ahead"
    else:  # it starts: the lane change is under way (the test's path itself stays on its lane)
        assert ego.state.s > change[0] + 5.0 and ego.stop_foes.get("gap", set()) <= {"ahead"}
    close_sumo(sim)
    assert collisions(tmp_path) == []


def test_a_lane_change_blocked_just_before_its_start_needs_no_emergency_braking(sims, tmp_path):
    """A car that turns up on the target lane beside the change's start when the ego, at 3 m/s,
    is 0.5 m before it: stopping there took an emergency stop (SUMO's "emergency braking"
    warning). The ego may stop up to _LANE_CHANGE_STOP_INTO_M into the change, where its path
    is still on its lane: it brakes within its decel, waits there, and changes once the car has
    gone."""
    change = (30.0, 46.0, +1)
    sim, ego = _ego_before_a_lane_change(sims, tmp_path, change)
    sim.route.add("r", ["WC", "CE"])
    speeds, added = [], False
    for _ in range(600):
        sim.simulationStep()
        ego.step()
        speeds.append(ego.v)
        if not added and ego.state.s >= change[0] - 0.5:
            assert ego.v == pytest.approx(3.0)
            _add_standing(sim, "late", "r", departLane="1",
                          departPos=repr(sim.vehicle.getLanePosition("ego") + change[0] - ego.state.s))
            added = True
    decel = max(a - b for a, b in zip(speeds, speeds[1:])) / sim.simulation.getDeltaT()
    assert decel <= SpeedParams().decel_mps2 + 1e-6
    assert added and ego.safety.reason == "gap" and ego.safety.foe == "late" and ego.v == 0.0
    assert ego.state.s < change[0] + _LANE_CHANGE_STOP_INTO_M
    sim.vehicle.setSpeed("late", 13.0)  # it leaves: the change goes on
    for _ in range(400):
        sim.simulationStep()
        ego.step()
    assert ego.state.s > change[1]
    close_sumo(sim)
    sims.remove(sim)
    assert collisions(tmp_path) == []
    assert "Vehicle 'ego' performs emergency braking" not in (tmp_path / "sumo.log").read_text()


def _lanes_driven(sims, sim, ego, max_steps: int = 4000) -> list[str]:
    """SUMO's lane of the ego at each step it drives (until it arrives), then SUMO closed."""
    lanes, steps = [], 0
    while ego.step() and steps < max_steps:
        sim.simulationStep()
        steps += 1
        if ego.departed and not ego.arrived:
            lanes.append(sim.vehicle.getLaneID("ego"))
    close_sumo(sim)
    sims.remove(sim)
    return lanes


def _grid_two_lanes(tmp_path):
    net = tmp_path / "grid2.net.xml"
    subprocess.run([sumolib.checkBinary("netgenerate"), "--grid", "--grid.number", "4", "--default.lanenumber", "2",
                    "-o", str(net)], check=True, capture_output=True)
    return load_network(net)


def test_junction_turns_stay_near_their_internal_lanes(tmp_path):
    """Wide left turns (two-lane roads, internal waiting points) follow SUMO's internal lanes."""
    from sumo_crossroads.planning.via_check import deviation_from_internal_lane

    network = _grid_two_lanes(tmp_path)
    for a, b in (("C2C1", "D1D2"), ("B2B1", "C1C2"), ("A1B1", "B1B2")):
        p = plan(network, a, b)
        devs = [deviation_from_internal_lane(network, p.path, m) for m in p.maneuvers if m.junction]
        devs = [d for d in devs if d is not None]
        assert devs and max(devs) <= p.params.max_via_deviation_m, (a, b, devs)


def test_a_follower_sees_the_ego_through_a_left_turn(sims, tmp_path):
    """The ego stays on SUMO's lanes through a left turn with an internal waiting point, so the
    vehicle following it through the junction never drives into it."""
    from sumo_crossroads.sim.driver import MpcDriver

    network = _grid_two_lanes(tmp_path)
    p = plan(network, "C2C1", "D1D2")
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    driver = MpcDriver(p.path)
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m))
    sim.route.add("follow", list(p.edges))
    added, off_network = False, 0
    while True:
        sim.simulationStep()
        if not ego.step():
            break
        if ego.departed:
            off_network += sim.vehicle.getLaneID("ego") == ""
            if not added and sim.simulation.getTime() > ego.t_departed + 3.0:
                sim.vehicle.add("follower", "follow", depart="now", departLane="1", departSpeed="max")
                added = True
    assert ego.arrived and added and off_network == 0
    close_sumo(sim)
    assert collisions(tmp_path) == []


@pytest.mark.parametrize("first_m", [2.0, 0.3])
def test_a_first_edge_shorter_than_the_body_departs_where_the_front_is(sims, tmp_path, first_m):
    """Departing on a 2 m or a 0.3 m edge (a roundabout's piece; game/bs3d has one of 0.28 m)
    the front bumper is already beyond it: SUMO inserts the ego with its front where it is, on
    the next edge, so the first placement does not jump it forward (it had departed at the first
    edge's end: 3.4 m in the first step from a 0.28 m edge, "implied speed" in sumo.log)."""
    from sumo_crossroads.sim.driver import MpcDriver
    from sumo_crossroads.sim.placement import front_bumper_scalar

    (tmp_path / "n.nod.xml").write_text(
        '<nodes>\n  <node id="S" x="-60" y="0" type="priority"/>\n  <node id="A" x="0" y="0" type="priority"/>\n'
        f'  <node id="B" x="{first_m}" y="0" type="priority"/>\n  <node id="E" x="80" y="0" type="priority"/>\n</nodes>\n')
    (tmp_path / "n.edg.xml").write_text(
        '<edges>\n  <edge id="SA" from="S" to="A"/>\n  <edge id="AB" from="A" to="B"/>\n'
        '  <edge id="BE" from="B" to="E"/>\n</edges>\n')
    net_file = tmp_path / "short.net.xml"
    subprocess.run([sumolib.checkBinary("netconvert"), "-n", str(tmp_path / "n.nod.xml"), "-e", str(tmp_path / "n.edg.xml"),
                    "-o", str(net_file), "--no-turnarounds"], check=True, capture_output=True)
    network = load_network(net_file)
    p = plan(network, "AB", "BE")
    length = network.net.getEdge("AB").getLength()
    driver = MpcDriver(p.path, "bicycle")  # its front bumper 3.6 m ahead of the guiding point
    assert driver.front_offset_m > length + 1.0
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m))
    front = front_bumper_scalar(ego.state.x, ego.state.y, ego.state.theta, ego.front_offset_m)
    sim.simulationStep()
    inserted = sim.vehicle.getPosition("ego")
    assert ego.step() and ego.departed
    assert sim.vehicle.getRoadID("ego") == "BE" and np.hypot(inserted[0] - front[0], inserted[1] - front[1]) < 0.2
    steps = 0
    while ego.step() and steps < 2000:
        sim.simulationStep()
        steps += 1
    assert ego.arrived
    close_sumo(sim)
    sims.remove(sim)
    assert "implied speed" not in (tmp_path / "sumo.log").read_text()
    assert collisions(tmp_path) == []


@pytest.mark.parametrize("follower", [False, True])
def test_a_front_beyond_a_short_first_edge_inside_a_junction_is_inserted_there(sims, tmp_path, follower):
    """A 0.2 m first edge right before a wide junction (game/bs3d's 0.28 m one): the front bumper
    at the start is on the junction's internal lane, where SUMO cannot insert. The ego is added
    with its front there (it had departed at the first edge's end and been leapt 3.4 m by the
    first placement, "implied speed" in sumo.log), and only once the place has SUMO's insertion
    gaps: a car coming along the route behind keeps it waiting until it has gone through."""
    from sumo_crossroads.sim.driver import MpcDriver
    from sumo_crossroads.sim.placement import front_bumper_scalar

    network = plain_network(
        tmp_path, "shortj",
        '<nodes>\n  <node id="S" x="-60" y="0" type="priority"/>\n  <node id="A" x="0" y="0" type="priority"/>\n'
        '  <node id="B" x="12" y="0" type="priority"/>\n  <node id="E" x="90" y="0" type="priority"/>\n'
        '  <node id="N" x="12" y="60" type="priority"/>\n  <node id="D" x="12" y="-60" type="priority"/>\n</nodes>\n',
        '<edges>\n  <edge id="SA" from="S" to="A" priority="2"/>\n  <edge id="AB" from="A" to="B" priority="2"/>\n'
        '  <edge id="BE" from="B" to="E" priority="2"/>\n  <edge id="NB" from="N" to="B" numLanes="3" priority="1"/>\n'
        '  <edge id="BD" from="B" to="D" numLanes="3" priority="1"/>\n</edges>\n', "--no-turnarounds")
    p = plan(network, "AB", "BE")
    driver = MpcDriver(p.path, "bicycle")
    assert driver.front_offset_m > network.net.getEdge("AB").getLength() + 3.0
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    if follower:  # 13.9 m/s, 25 m before the first edge
        sim.route.add("through", ["SA", "AB", "BE"])
        sim.vehicle.add("car", "through", depart="now", departPos="35", departSpeed="13.9")
        sim.simulationStep()
        assert "car" in sim.vehicle.getIDList()
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m))
    front = front_bumper_scalar(ego.state.x, ego.state.y, ego.state.theta, ego.front_offset_m)
    gap_at_departure = None
    steps = 0
    while steps < 2000:
        sim.simulationStep()
        steps += 1
        was_departed = ego.departed
        if not ego.step():
            break
        if ego.departed and not was_departed:
            at = sim.vehicle.getPosition("ego")
            assert sim.vehicle.getLaneID("ego").startswith(":B_")
            assert np.hypot(at[0] - front[0], at[1] - front[1]) < 0.2
            if follower:  # gone through the ego's place, ahead by its minGap at least
                gap_at_departure = body_gap_m(sim, "ego", "car")
                assert sim.vehicle.getLanePosition("car") > sim.vehicle.getLanePosition("ego")
    assert ego.arrived
    if follower:
        assert gap_at_departure >= sim.vehicletype.getMinGap("DEFAULT_VEHTYPE")
        assert ego.stopped_s["insertion"] > 1.0 and ego.stop_foes["insertion"] == {"car"}
    else:
        assert ego.insertion_delay_s == pytest.approx(sim.simulation.getDeltaT())
    close_sumo(sim)
    sims.remove(sim)
    assert "implied speed" not in (tmp_path / "sumo.log").read_text()
    assert collisions(tmp_path) == []


def test_the_ego_looks_behind_before_it_reverses(sims, tmp_path):
    """sim.reversing on a dead end's three-point turn, with real SUMO cars placed around it: a car
    within reach of what the ego's body still sweeps reversing blocks it, standing or coming
    towards that area fast enough; the same car further off, or driving away, does not; nothing
    is looked at before LOOK_AHEAD_M ahead of the cusp. (SUMO's followers do not expect their
    leader to back towards them: a rear-end at a dead end in the evaluation.)"""
    from sumo_crossroads.network import build_dead_end
    from sumo_crossroads.sim.driver import MpcDriver
    from sumo_crossroads.sim.reversing import LOOK_AHEAD_M, REVERSE_MARGIN_M, ReverseWatch

    network = load_network(build_dead_end(tmp_path, lanes=1))
    p = plan(network, "in", "out")
    driver, body = MpcDriver(p.path), VehicleParams()
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    watch = ReverseWatch(sim, "ego", p.path, driver.path_front_offset_m, body.length_m, body.width_m,
                         plan_lane_track(p, network, driver.path_front_offset_m))
    s0, s1, _s, sweep, _lanes = watch.spans[0]
    assert (s0, s1) == (pytest.approx(p.path.cusps[0]), pytest.approx(p.path.cusps[1]))
    sim.route.add("back", ["side", "in", "out"])
    sim.vehicle.add("car", "back", depart="now", departPos="0", departSpeed="0")
    sim.simulationStep()
    sim.vehicle.setSpeedMode("car", 0)
    # the car on the street heading for the dead end (+x): where its front end (inset by half its
    # width, the capsule's end) is this far from the rear bumper's sweep
    lane_y = float(network.edge("in").getLane(0).getShape()[0][1])
    xs = np.linspace(80.0, 100.0, 2001)
    clear = np.array([np.hypot(sweep[:, 0] - (x - 0.9), sweep[:, 1] - lane_y).min() for x in xs]) - body.width_m
    near = float(xs[np.flatnonzero(clear <= 0.5 * REVERSE_MARGIN_M)[0]])
    far = float(xs[np.flatnonzero(clear <= REVERSE_MARGIN_M + 8.0)[0]])

    def car_at(front_x: float, speed: float, angle: float = 90.0) -> str | None:
        sim.vehicle.moveToXY("car", "in", 0, front_x, lane_y, angle, 2)
        sim.vehicle.setSpeed("car", speed)
        sim.simulationStep()
        return watch.blocker(s0)

    assert car_at(near, 0.0) == "car"
    assert car_at(far, 0.0) is None
    assert car_at(far, 12.0) == "car"  # coming up fast: there before the ego has backed up
    assert car_at(far, 12.0, angle=270.0) is None  # driving away from it
    assert car_at(near, 0.0) == "car" and watch.blocker(s0 - LOOK_AHEAD_M - 0.5) is None
    assert watch.blocker(s1 + 0.1) is None  # past the reverse piece


def test_the_ego_departs_close_before_a_junction_without_priority(sims, tmp_path):
    """On SUMO's DRT example network the first lane of 172013798#0 is 4.1 m long and its left
    turn has no priority: the ego's departure speed must be one SUMO's insertion accepts. SUMO
    checks it with Krauss's stop speed (reaction time included) and refuses a faster one for good
    ("unpriorised junction too close": the ego never departed)."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.driver import MpcDriver

    network = load_network(sumo_example_networks() / "DRT" / "osm.net.xml")
    p = plan(network, "172013798#0", "26991766#1")
    assert p.lane_plan.roads[0].entry_lane == 1 and network.edge("172013798#0").getLane(1).getLength() < 5.0
    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m))
    for _ in range(20):
        sim.simulationStep()
        ego.step()
    close_sumo(sim)
    sims.remove(sim)
    assert ego.departed and ego.insertion_delay_s <= 0.1
    assert "will not be able to depart" not in (tmp_path / "sumo.log").read_text()


def test_a_route_through_a_junction_twice_is_matched_to_the_pass_driven(sims, tmp_path):
    """On SUMO's game/grid6 the route gneE28 -> 0/0to0/1 passes junction 1/0 twice (north, then
    west after a loop round the block). SUMO's map matching scans the whole route ahead: it put
    the ego crossing 1/0 the first time onto its second pass for a second (a 302 m jump, "implied
    speed" in sumo.log). SUMO holds the route only up to that second pass until the first is
    behind."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.driver import MpcDriver

    network = load_network(sumo_example_networks() / "grid6" / "grid6.net.xml")
    p = plan(network, "gneE28", "0/0to0/1")
    junctions = [network.edge(r).getToNode().getID() for r in p.route.roads]
    assert junctions.count("1/0") == 2
    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m),
                     speed=SpeedParams(set_speed_mps=8.0))
    held, steps = [], 0
    while ego.step() and steps < 8000:
        sim.simulationStep()
        steps += 1
        if ego.departed and not ego.arrived and steps % 20 == 0:
            held.append(sim.vehicle.getRoute("ego")[-1])
    close_sumo(sim)
    sims.remove(sim)
    assert ego.arrived
    assert held[0] != p.edges[-1] and held[-1] == p.edges[-1]  # cut before the second pass, then whole
    assert "implied speed" not in (tmp_path / "sumo.log").read_text()


def test_sumos_route_index_is_asked_only_near_a_change_of_edge(sims, tmp_path, monkeypatch):
    """The ego asks SUMO's route index (to re-set the route SUMO holds on a change of edge) only
    within ROUTE_CHECK_M of a change of edge along its lane track: on game/grid6's route through a
    junction twice, SUMO holds the same route at every step as when asked every step, with far
    fewer questions."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim import ego as ego_module
    from sumo_crossroads.sim.driver import MpcDriver

    network = load_network(sumo_example_networks() / "grid6" / "grid6.net.xml")
    p = plan(network, "gneE28", "0/0to0/1")

    def drive(check_m):
        monkeypatch.setattr(ego_module, "ROUTE_CHECK_M", check_m)
        sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
        asked = []
        real = sim.vehicle.getRouteIndex
        monkeypatch.setattr(sim.vehicle, "getRouteIndex", lambda veh_id: asked.append(veh_id) or real(veh_id))
        driver = MpcDriver(p.path)
        ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.front_offset_m),
                         speed=SpeedParams(set_speed_mps=8.0))
        held = []
        while ego.step() and len(held) < 8000:
            sim.simulationStep()
            if ego.departed and not ego.arrived:
                held.append((tuple(sim.vehicle.getRoute("ego")), sim.vehicle.getLaneID("ego")))
        monkeypatch.undo()
        close_sumo(sim)
        sims.remove(sim)
        assert ego.arrived
        return held, len(asked)

    every_step, asked_every_step = drive(float("inf"))
    near_changes, asked_near = drive(ego_module.ROUTE_CHECK_M)
    assert near_changes == every_step
    assert len({route for route, _lane in every_step}) > 2  # the route was re-set along the way
    assert asked_near < 0.7 * asked_every_step


def test_a_junction_crossed_twice_keeps_the_ego_on_the_second_pass(sims, tmp_path):
    """A route round a block crosses junction C twice, south and then east (one-way roads; the
    way straight on is the loop). SUMO keeps the edges passed in the vehicle's route and its map
    matching scans them backwards, where a passed lane as near as the ego's own wins (anywhere on
    its surface: a tie, broken by the lower numerical id): crossing C the second time SUMO put the
    ego onto the first pass's internal lane (a 302 m jump, "implied speed" in sumo.log; on
    game/grid6 and game/bs3d). SUMO's route holds only the road just passed behind the ego: on
    its second pass SUMO has the ego on the second pass's lanes all the way."""
    nodes = "<nodes>" + "".join(f'<node id="{n}" x="{x}" y="{y}" type="priority"/>' for n, x, y in (
        ("N", 0, 100), ("C", 0, 0), ("S", 0, -100), ("SW", -100, -100), ("W", -100, 0), ("E", 100, 0))) + "</nodes>"
    edges = "<edges>" + "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>' for e, a, b in (
        ("nc", "N", "C"), ("cs", "C", "S"), ("ssw", "S", "SW"), ("sww", "SW", "W"), ("wc", "W", "C"),
        ("ce", "C", "E"))) + "</edges>"
    cons = '<connections><connection from="nc" to="cs"/><connection from="wc" to="ce"/></connections>'
    network = plain_network(tmp_path, "loop", nodes, edges, "--no-turnarounds", connections=cons)
    p = plan(network, "nc", "ce")
    assert p.edges == ("nc", "cs", "ssw", "sww", "wc", "ce")
    first_pass = network.net.getEdge("nc").getConnections(network.net.getEdge("cs"))[0].getViaLaneID()
    body = VehicleParams()
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, PathFollower(p.path), body=body,
                     lane_track=plan_lane_track(p, network, body.front_bumper_offset_m))
    lanes = _lanes_driven(sims, sim, ego)
    assert ego.arrived
    second = lanes[lanes.index("wc_0"):]
    assert first_pass not in second and any(lane.startswith(":C_") for lane in second)
    log = (tmp_path / "sumo.log").read_text()
    assert "'ego' moved by TraCI" not in log, [ln for ln in log.splitlines() if "implied speed" in ln]


@pytest.mark.parametrize("model", ["paper", "bicycle"])
def test_a_three_point_turn_at_a_dead_end_is_driven_within_tolerance(tmp_path, model):
    """A whole run in SUMO through a one-lane dead end's three-point turn: both models arrive
    within 0.2 m of the path (the rear axle follows the pieces of a multi-point turn; under Eq. 8
    the guiding point between the axles had come to the first cusp with its yaw 0.22-0.25 rad off
    the reverse piece's and tracked it 0.85 m off), with the cusps driven at a standstill."""
    from sumo_crossroads.network import build_dead_end
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    net = build_dead_end(tmp_path, lanes=1)
    out = tmp_path / model
    result = run_scenario(RunConfig(origin="in", destination="out", net=str(net), out_dir=str(out), model=model,
                                    figures=False), progress=False)
    m = result.metrics
    assert m["reached_destination"] and m["collisions_ego"] == 0
    assert m["max_abs_lateral_error_m"] <= 0.2
    assert "multi_point_turn" in [k["kind"] for k in json.loads((out / "plan.json").read_text())["maneuvers"]]
    v = result.trajectory["v"]
    assert (v < -0.1).any() and (v > 0.1).any()


@pytest.mark.parametrize("lanes, model", [(1, "paper"), (1, "bicycle"), (2, "paper")])
def test_a_dead_end_turnaround_has_no_jump_and_its_follower_keeps_clear(sims, tmp_path, lanes, model):
    """A three-point turn at a dead end (netconvert's turnaround lane, a U round the lanes' ends
    bulging 1.6 m beyond them) in real SUMO with a car following the ego in: SUMO maps the front
    bumper onto the nearest lane of the route; a turn kept before the lanes' end crossed that U on
    the near side of its arc, where the nearest point jumps from one arm to the other (3.5 m in a
    0.05 s step, "implied speed" in sumo.log). The turn reaches as deep as SUMO's own turnaround
    does: no jump; the follower turns round past the ego while it waits to reverse, and SUMO
    reports no collision. Both models: the rear axle follows a multi-point turn, so the front
    bumper is as far ahead of the path under Eq. 8 as for the bicycle."""
    from sumo_crossroads.network import build_dead_end
    from sumo_crossroads.sim.driver import MpcDriver

    network = load_network(build_dead_end(tmp_path, lanes=lanes, length_m=60.0))
    p = plan(network, "in", "out")
    assert p.path.gears == (1, -1, 1)
    depth = max((pt[0] for pt in network.net.getLane(":J1_0_0").getShape()), default=0.0) - 60.0
    assert depth > 1.0 and max(p.path.sample(0.1)[1]) > 60.0  # beyond the lanes' end, as SUMO's turnaround
    driver = MpcDriver(p.path, model=model)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    sim.route.add("follow", ["side", "in", "out"])
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.path_front_offset_m))
    steps = 0
    while ego.step() and steps < 3000:
        sim.simulationStep()
        steps += 1
        if steps == 40:  # once the ego is on its way: a car from the side road into the dead end behind it
            sim.vehicle.add("car", "follow", depart="now", departLane="0", departPos="10", departSpeed="0")
    close_sumo(sim)
    sims.remove(sim)
    assert ego.arrived
    log = (tmp_path / "sumo.log").read_text()
    assert "'ego' moved by TraCI" not in log, [ln for ln in log.splitlines() if "implied speed" in ln]
    assert collisions(tmp_path) == []


@pytest.mark.parametrize("sidewalk_m", [2.0, 3.0])
def test_a_dead_end_turnaround_with_sidewalks_has_no_jump(sims, tmp_path, sidewalk_m):
    """A dead end whose roads have sidewalks (game/DRT's): the car lanes are lane 1, and no
    three-point turn as deep as SUMO's turnaround lane fits within the lanes, so the turn crosses
    that U (and, with wider sidewalks, the road's centre line) before its arc: SUMO's lane
    position of the front bumper leaps from one arm of the U to the other (3.3 m in a 0.05 s
    step), or from the incoming lane to the outgoing one (6.6 m), while it moves centimetres. The
    ego is placed there at once: no "implied speed" warning."""
    nodes = ('<nodes><node id="S" x="-60" y="0"/><node id="J0" x="0" y="0" type="priority"/>'
             '<node id="J1" x="60" y="0" type="dead_end"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="8.33" sidewalkWidth="{sidewalk_m}"/>'
                    for e, a, b in (("side", "S", "J0"), ("in", "J0", "J1"), ("out", "J1", "J0")))
    network = plain_network(tmp_path, "sidewalks", nodes, f"<edges>{edges}</edges>")
    p = plan(network, "in", "out")
    assert p.path.gears == (1, -1, 1) and network.edge("in").getLanes()[0].getPermissions() == {"pedestrian"}
    _arrives_without_a_jump(sims, tmp_path, network, p)


def _arrives_without_a_jump(sims, tmp_path, network, p):
    """Drive plan p with the MPC alone in SUMO: the ego arrives, and SUMO logs no jump of it."""
    from sumo_crossroads.sim.driver import MpcDriver

    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.path_front_offset_m))
    steps = 0
    while ego.step() and steps < 3000:
        sim.simulationStep()
        steps += 1
    close_sumo(sim)
    sims.remove(sim)
    assert ego.arrived
    log = (tmp_path / "sumo.log").read_text()
    assert "'ego' moved by TraCI" not in log, [ln for ln in log.splitlines() if "implied speed" in ln]


def _through_street(tmp_path, lanes: int = 1):
    """A two-way street J0 - J1 and a one-way road on from J0 to S: from `out` (J1 -> J0) the way
    on is `away` (J0 -> S) or SUMO's turnaround at J0 onto `in`."""
    nodes = ('<nodes><node id="S" x="-100" y="0"/><node id="J0" x="0" y="0" type="priority"/>'
             '<node id="J1" x="100" y="0"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="{lanes}" speed="13.89"/>'
                    for e, a, b in (("away", "J0", "S"), ("in", "J0", "J1"), ("out", "J1", "J0")))
    return plain_network(tmp_path, "t", nodes, f"<edges>{edges}</edges>")


def test_a_turnaround_at_a_junction_with_another_way_on_has_no_jump(sims, tmp_path):
    """SUMO's turnaround at a junction that is not a dead end is the same U round the lanes' ends:
    the three-point turn reaches as deep as it does there too (kept before the lane's end, SUMO
    mapped the front bumper from one arm of the U to the other: 3.4 m in a step, an "implied
    speed" warning, on game/square's junctions)."""
    network = _through_street(tmp_path)
    p = plan(network, "out", "in")
    assert p.route.roads == ("out", "in") and p.path.gears == (1, -1, 1)
    assert min(p.path.sample(0.1)[1]) < float(network.edge("out").getLane(0).getShape()[-1][0])  # into J0
    _arrives_without_a_jump(sims, tmp_path, network, p)


@pytest.mark.parametrize("with_fleet", [False, True])
def test_the_road_after_a_turnaround_is_given_to_sumo_only_near_it(tmp_path, with_fleet):
    """A road followed by its own reverse (a turnaround): the reverse road's lanes lie beside it
    all along, and SUMO's map matching, which scans the route ahead, put the ego onto them for a
    step where it entered the road (a 179 m jump on game/A10KW). SUMO holds the route only up to
    the turnaround's road until the front bumper is TURNAROUND_REVEAL_M from its end; the ego,
    alone or in an EgoFleet (whose egos had never been given more of their route), arrives without
    a jump."""
    import sumo_crossroads
    from sumo_crossroads.sim.ego import TURNAROUND_REVEAL_M
    from sumo_crossroads.sim.fleet import EgoFleet

    network = _through_street(tmp_path)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log",
                                     str(tmp_path / "sumo.log"), "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network)
        fleet = EgoFleet(sim, batch_min=1) if with_fleet else None
        if fleet is not None:
            fleet.add(ego)
        track = ego.lane_track
        s_leave = float(track.s_start[max(k for k, e in enumerate(track.edge_ids) if e == "out") + 1])
        seen = []
        for _ in range(6000):
            sim.simulationStep()
            if not (ego.step() if fleet is None else fleet.step()):
                break
            if ego.departed and not ego.arrived:
                seen.append((ego.state.s, "in" in sim.vehicle.getRoute("ego")))
    assert ego.arrived
    s, has_in = np.array(seen).T
    assert not has_in[s < s_leave - TURNAROUND_REVEAL_M - 1.0].any()
    assert has_in[s > s_leave - TURNAROUND_REVEAL_M + 1.0].all()
    assert "'ego' moved by TraCI" not in (tmp_path / "sumo.log").read_text()


def test_a_turnaround_in_a_junction_looks_out_for_crossing_traffic(sims, tmp_path):
    """A three-point turn at a junction with a road crossing it: the turn reaches into the
    junction as SUMO's turnaround does, beyond SUMO's lanes, where crossing traffic does not yield
    to the ego (a car crossing drove into the reversing ego on game/bs3d). Before it reverses the
    ego looks out for vehicles on every lane into the junction: a car coming down the crossing
    road blocks it, the same car far off does not."""
    from sumo_crossroads.sim.driver import MpcDriver
    from sumo_crossroads.sim.reversing import ReverseWatch

    nodes = ('<nodes><node id="JE" x="100" y="0"/><node id="J0" x="0" y="0" type="priority"/>'
             '<node id="JN" x="0" y="100"/><node id="JS" x="0" y="-100"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>' for e, a, b in
                    (("out", "JE", "J0"), ("in", "J0", "JE"), ("down", "JN", "J0"), ("south", "J0", "JS")))
    network = plain_network(tmp_path, "x", nodes, f"<edges>{edges}</edges>")
    p = plan(network, "out", "in")
    assert p.path.gears == (1, -1, 1)
    driver, body = MpcDriver(p.path), VehicleParams()
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    watch = ReverseWatch(sim, "ego", p.path, driver.path_front_offset_m, body.length_m, body.width_m,
                         plan_lane_track(p, network, driver.path_front_offset_m))
    s0 = watch.spans[0][0]
    assert "down_0" in watch.spans[0][4]
    sim.route.add("cross", ["down", "south"])
    sim.vehicle.add("car", "cross", depart="now", departPos="0", departSpeed="0")
    sim.simulationStep()
    sim.vehicle.setSpeedMode("car", 0)
    top = float(network.edge("down").getLane(0).getShape()[-1][1])  # the crossing road's stop line
    x_lane = float(network.edge("down").getLane(0).getShape()[-1][0])

    def car_at(front_y: float, speed: float) -> str | None:
        sim.vehicle.moveToXY("car", "down", 0, x_lane, front_y, 180.0, 2)
        sim.vehicle.setSpeed("car", speed)
        sim.simulationStep()
        return watch.blocker(s0)

    assert car_at(top + 8.0, 12.0) == "car"  # coming fast: in the junction before the ego has backed up
    assert car_at(top + 60.0, 0.0) is None


def test_a_turnaround_across_a_stream_yields_at_the_line_for_the_whole_turn(tmp_path):
    """A three-point turn at a junction a priority stream goes straight through (SUMO's
    turnaround link from `out` onto `in`, minor, has an internal waiting point; the stream from
    `inw` merges onto `in`): the turn sweeps the stream's path forward, back and forward again for
    about 7 s, where SUMO's link is 2.3 m. The ego waits before the line, not at SUMO's waiting
    point inside the junction, until the stream leaves it time for the whole turn. (It had yielded
    at the line only to the foes before the waiting point, driven in and braked hard there for the
    stream, which braked for it to 4.5 m/s.)"""
    import sumo_crossroads
    from sumo_crossroads.sim.safety import turn_stop_back_m

    network = street_with_turnaround(tmp_path, "street", "priority")
    turnaround = network.net.getEdge("out").getConnections(network.net.getEdge("in"))[0]
    assert turnaround.getDirection() == "t" and turnaround.getState() == "m"
    via = network.net.getLane(turnaround.getViaLaneID())
    assert any(c.getViaLaneID() for c in via.getOutgoing())  # an internal waiting point
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=60.0)
        assert ego.driver.path.gears == (1, -1, 1)
        sim.route.add("through", ["inw", "in"])
        stream_min_v, waited_on = [1e9], set()

        def watch(_t):
            if ego.safety.reason == "yield" and ego.v < 0.05:
                waited_on.add(round(ego.state.s, 2))
            for veh in sim.vehicle.getIDList():
                if veh.startswith("through") and sim.vehicle.getRoadID(veh) == "inw" and sim.vehicle.getLanePosition(veh) > 30.0:
                    stream_min_v[0] = min(stream_min_v[0], sim.vehicle.getSpeed(veh))

        k = drive_with_stream(sim, ego, "through", 9.0, 60.0, 300.0, watch)
    track = ego.lane_track
    entry = float(track.s_start[next(k for k, lane in enumerate(track.lane_ids) if lane.startswith(":J0_"))])
    assert ego.arrived and k >= 5 and ego.stopped_s.get("yield", 0.0) > 5.0
    # before the line (the front where the lane track enters the junction), not inside
    back = turn_stop_back_m(network.net.getLane("out_0").getWidth())
    assert waited_on and entry - back - 1.0 <= min(waited_on) and max(waited_on) <= entry - 0.5
    text = log.read_text()
    assert "emergency braking" not in text and "collision" not in text
    assert stream_min_v[0] > 6.0


def _turn_with_followers(tmp_path, network, oncoming: list[str], car_pos_m: float, car_t_s: float, followers: int,
                        speed: float = 3.0, until_s: float = 250.0):
    """The ego from `out` to `in` on `network` (a three-point turn at J0; set speed `speed`),
    `followers` cars added behind it on `out`, one every 2 s from its departure, going straight
    on through J0 onto `outw`, and a car on route `oncoming` added `car_pos_m` along its first
    road at `car_t_s`, every car at 13.89 m/s. Returns (the ego, the least gap between its body
    and the car's, where the car was when the ego first yielded, the roads the ego stood on
    yielding, SUMO's log, the least gap between its body and a follower's, whether a follower
    was in J0 while the ego's front was). The ego's body is its own (`front_xy`,
    `front_angle`): in its turn SUMO is shown it waiting at the line."""
    import math

    import sumo_crossroads

    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0, speed=speed)
        assert ego.driver.path.gears == (1, -1, 1)
        track = ego.lane_track
        entry, exit_ = next((c[0], c[1]) for c in ego.safety.turn_crossings() if c[2] == "J0")
        sim.route.add("follow", ["out", "outw"])
        sim.route.add("oncoming", oncoming)
        added, gap, car_at_line, waited_on = 0, math.inf, None, set()
        follower_gap, follower_inside = math.inf, False
        while sim.simulation.getTime() < until_s:
            t = sim.simulation.getTime()
            if ego.departed and added < followers and round(t * 20) % 40 == 0:
                sim.vehicle.add(f"f{added}", "follow", depart="now", departPos="0", departSpeed="max")
                added += 1
            if abs(t - car_t_s) < 1e-6:
                sim.vehicle.add("car", "oncoming", depart="now", departPos=str(car_pos_m), departSpeed="max")
            sim.simulationStep()
            if not ego.step():
                break
            if ego.safety.reason == "yield" and ego.v < 0.05:
                waited_on.add(track.edge_ids[track.index_at(ego.state.s)])
                if car_at_line is None:
                    car_at_line = sim.vehicle.getRoadID("car")
            ego_body = body_corners(*ego.front_xy, ego.front_angle, sim.vehicle.getLength("ego"), sim.vehicle.getWidth("ego"))
            for other in sim.vehicle.getIDList():
                if other != "ego" and (other == "car" or other.startswith("f")):
                    x, y = sim.vehicle.getPosition(other)
                    g = separation_m(ego_body, body_corners(x, y, sim.vehicle.getAngle(other), sim.vehicle.getLength(other),
                                                            sim.vehicle.getWidth(other)))
                    if other == "car":
                        gap = min(gap, g)
                    else:
                        follower_gap = min(follower_gap, g)
                        follower_inside |= entry <= ego.state.s < exit_ and sim.vehicle.getLaneID(other).startswith(":J0_")
    assert ego.arrived and added == followers
    return ego, gap, car_at_line, waited_on, log.read_text(), follower_gap, follower_inside


@pytest.mark.parametrize("followers", [4, 0])
def test_a_turnarounds_followers_wait_behind_it_at_the_line(tmp_path, followers):
    """A three-point turn at J0 with `followers` cars following the ego at its 3 m/s, straight
    on through J0; a car from the other side, at 13.89 m/s, is not due for the turn's own time
    (7 s). SUMO's drivers see vehicles on lanes only: with the ego off them, the followers drove
    on through the junction once its back had left their lane, into the way its reverse piece
    sweeps, and the ego waited at its cusp until they had passed (there the car, which could not
    see it either, drove into it; on game/bs3d and game/square too). Now SUMO is shown the ego
    waiting at the line through its turn: the followers stop behind it, none comes into the
    junction while the ego is in it, and the ego turns at once, ahead of the car, with or
    without followers."""
    network = street_with_turnaround(tmp_path, "street", "priority", east_m=300.0, through=True)
    ego, gap, _car_at, _waited, text, follower_gap, follower_inside = _turn_with_followers(
        tmp_path, network, ["inw", "in"], 0.0, 14.5, followers)
    assert gap > 1.0, gap  # (the car had driven 0.97 m into the ego)
    assert "collision" not in text and "emergency braking" not in text, text
    assert "'ego' moved by TraCI" not in text, text
    assert ego.stopped_s.get("yield", 0.0) == 0.0 and ego.stopped_s.get("reverse", 0.0) < 1.0, ego.stopped_s
    assert not follower_inside and follower_gap > 1.0, (follower_inside, follower_gap)


def _street_in_three_parts(tmp_path):
    """street_with_turnaround's street (a three-point turn from `out` to `in` at J0) with the
    road from the west in three parts, inw3, inw2 and inw (840, 100 and 60 m), and back."""
    nodes = ('<nodes><node id="W3" x="-1000" y="0"/><node id="W2" x="-160" y="0"/><node id="W" x="-60" y="0"/>'
             '<node id="J0" x="0" y="0" type="priority"/><node id="E" x="300" y="0"/></nodes>')
    edges = "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
                    for e, a, b in (("inw3", "W3", "W2"), ("inw2", "W2", "W"), ("inw", "W", "J0"), ("outw", "J0", "W"),
                                    ("outw2", "W", "W2"), ("outw3", "W2", "W3"), ("in", "J0", "E"), ("out", "E", "J0")))
    return plain_network(tmp_path, "street3", nodes, f"<edges>{edges}</edges>",
                         connections='<connections><connection from="out" to="in" fromLane="0" toLane="0"/>'
                                     '<connection from="out" to="outw" fromLane="0" toLane="0"/></connections>')


def test_a_turnaround_looks_for_oncoming_cars_as_far_back_as_its_time_reaches(tmp_path):
    """The same turn at 1.5 m/s, with the road from the west in three parts (840, 100 and 60 m):
    the oncoming car is on the farthest, about 180 m away, when the ego comes to the line. The
    turn's time (about 14 s) reaches that far at 13.89 m/s; the lanes before a foe lane had been
    looked along for 150 m only, and the car drove into the ego at its cusp."""
    ego, gap, car_at_line, _waited, text, _fg, _fi = _turn_with_followers(
        tmp_path, _street_in_three_parts(tmp_path), ["inw3", "inw2", "inw", "in"], 500.0, 40.0, 0, speed=1.5, until_s=400.0)
    assert car_at_line == "inw3" and ego.stopped_s.get("yield", 0.0) > 5.0, (car_at_line, ego.stopped_s)
    assert gap > 1.0, gap
    assert "collision" not in text and "emergency braking" not in text, text


def test_the_far_look_for_a_foe_lane_is_not_the_near_look_asked_before(tmp_path):
    """The lanes looked along for a foe lane's vehicles were kept per foe lane: once asked for
    the usual 150 m, a multi-point turn's look as far back as its time reaches (`far`) got those
    150 m lanes again, and a car 180 m back was not found. Now it is, and the near look still
    does not reach it."""
    import sumo_crossroads

    network = _street_in_three_parts(tmp_path)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0)
        sim.route.add("oncoming", ["inw3", "inw2", "inw", "in"])
        sim.vehicle.add("car", "oncoming", depart="now", departPos="820", departSpeed="13.89")
        while not ego.departed:
            sim.simulationStep()
            ego.step()
        assert sim.vehicle.getRoadID("car") == "inw3"
        via = next(link[4] for link in sim.lane.getLinks("inw_0") if link[0] == "in_0")
        for _ in range(2):  # (asked twice: the second answer is the kept one)
            assert ego.safety._foe_coming("inw_0", (via,), 12.0, False) is None
            assert ego.safety._foe_coming("inw_0", (via,), 12.0, False, far=True) == "car"


def test_a_turnaround_at_a_red_light_waits_before_the_line_until_green(tmp_path):
    """A three-point turn at a signalised junction, its light red for the first 60 s, no other
    traffic: the ego stops before the line and enters the junction only on green. The turn's
    first arc swings the front bumper forward faster than the rear axle the speed is set for, so
    creeping up to the line on SUMO's stop speed carried the front over it; SUMO then had the ego
    on the internal lane, no light ahead, and it made its turn on red (game/square)."""
    import sumo_crossroads
    from sumo_crossroads.sim.safety import turn_stop_back_m

    network = street_with_turnaround(tmp_path, "lit", "traffic_light")
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        n_links = len(sim.trafficlight.getRedYellowGreenState("J0"))
        sim.trafficlight.setRedYellowGreenState("J0", "r" * n_links)
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=100.0)
        assert ego.driver.path.gears == (1, -1, 1)
        in_junction_on_red, stood = [], []
        while sim.simulation.getTime() < 200.0:
            t = sim.simulation.getTime()
            if t >= 60.0 and sim.trafficlight.getRedYellowGreenState("J0")[0] == "r":
                sim.trafficlight.setRedYellowGreenState("J0", "G" * n_links)
            sim.simulationStep()
            if not ego.step():
                break
            lane = sim.vehicle.getLaneID("ego")
            if t < 60.0:
                if lane.startswith(":"):
                    in_junction_on_red.append(round(t, 2))
                elif ego.v == 0.0 and t > 30.0:
                    stood.append(sim.lane.getLength(lane) - sim.vehicle.getLanePosition("ego"))
    assert not in_junction_on_red, in_junction_on_red[:3]
    assert stood and min(stood) >= turn_stop_back_m(network.net.getLane("out_0").getWidth()) - 0.2
    assert ego.arrived and ego.stopped_s.get("light", 0.0) > 20.0


def test_a_two_lane_left_turn_keeps_the_ego_on_its_own_internal_lane(sims, tmp_path):
    """Two two-way roads of two lanes meeting at a corner: both lanes turn left together, on one
    internal edge whose lanes are 12.9 m (inner) and 18.1 m long. The corner plan from the inner
    lane kept within 0.71 m of its internal lane, but the front bumper swung out over the outer
    lane mid-turn and SUMO mapped it there, at that lane's larger position (a 3.57 m jump, an
    "implied speed" warning; netgenerate grids). Beside a parallel internal lane the path keeps
    within PARALLEL_MAX_DEVIATION_M of its own: SUMO has the ego on the inner lane throughout."""
    from sumo_crossroads.planning.via_check import PARALLEL_MAX_DEVIATION_M, deviation_from_internal_lane
    from sumo_crossroads.sim.driver import MpcDriver

    nodes = '<nodes><node id="A" x="0" y="-100"/><node id="C" x="0" y="0" type="priority"/><node id="B" x="-100" y="0"/></nodes>'
    edges = "<edges>" + "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="2" speed="13.89"/>' for e, a, b in (
        ("in", "A", "C"), ("back", "C", "A"), ("out", "C", "B"), ("come", "B", "C"))) + "</edges>"
    network = plain_network(tmp_path, "corner", nodes, edges, "--no-turnarounds")
    inner = network.net.getEdge("in").getConnections(network.net.getEdge("out"))
    inner = next(c for c in inner if c.getFromLane().getIndex() == 1).getViaLaneID()
    assert len(network.net.getLane(inner).getEdge().getLanes()) == 2
    p = plan(network, "in", "out", depart_lane=1)
    devs = [deviation_from_internal_lane(network, p.path, m) for m in p.maneuvers if m.junction == "C"]
    assert max(d for d in devs if d is not None) <= PARALLEL_MAX_DEVIATION_M
    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.path_front_offset_m))
    lanes = set(_lanes_driven(sims, sim, ego))
    assert ego.arrived
    assert {lane for lane in lanes if lane.startswith(":")} == {inner}
    log = (tmp_path / "sumo.log").read_text()
    assert "'ego' moved by TraCI" not in log, [ln for ln in log.splitlines() if "implied speed" in ln]


def test_a_left_turn_waits_at_its_internal_waiting_point_and_clears_when_the_light_turns(sims, tmp_path):
    """A permissive left turn ('g') against a steady oncoming stream: the ego drives into the
    junction up to the turn's internal waiting point while its light is green (as SUMO's drivers
    do), lets the stream pass there without making it brake, and turns when the stream's light
    turns red, in the same cycle. Waiting at the stop line it found no gap in the whole green and
    stood a further red phase."""
    from sumo_crossroads.sim.driver import MpcDriver

    net_file = build_crossroads(tmp_path, tls=True, arm_m=150.0)
    network = load_network(net_file)
    p = plan(network, "WC", "CN", depart_pos=100.0)
    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(net_file, tmp_path, fcd="none")))
    tls = sim.trafficlight.getIDList()[0]
    state = sim.trafficlight.getRedYellowGreenState(tls)
    ego_link = next(i for i, group in enumerate(sim.trafficlight.getControlledLinks(tls))
                    if group and group[0][0] == "WC_0" and group[0][1] == "CN_0")
    assert state[ego_link] == "g"  # the first phase: a permissive left turn
    green_s = sim.trafficlight.getNextSwitch(tls)
    sim.route.add("oncoming", ["EC", "CW"])
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.path_front_offset_m))
    waited_inside, turned_at, k = 0.0, None, 0
    oncoming_min_v_in_green = 1e9
    while ego.step() and sim.simulation.getTime() < 200.0:
        t = sim.simulation.getTime()
        if t < green_s + 20.0 and round(t * 20) % 40 == 0:  # one every 2 s, on into the red
            sim.vehicle.add(f"on{k}", "oncoming", depart="now", departSpeed="max")
            k += 1
        sim.simulationStep()
        lane = sim.vehicle.getLaneID("ego") if ego.departed and not ego.arrived else ""
        if lane.startswith(":") and sim.vehicle.getSpeed("ego") < 0.05:
            waited_inside += ego.dt
        if turned_at is None and lane == "CN_0":
            turned_at = sim.simulation.getTime()
        if sim.simulation.getTime() < green_s:
            for veh in sim.vehicle.getIDList():
                if veh.startswith("on") and sim.vehicle.getLaneID(veh).startswith(":"):
                    oncoming_min_v_in_green = min(oncoming_min_v_in_green, sim.vehicle.getSpeed(veh))
    close_sumo(sim)
    sims.remove(sim)
    assert ego.arrived and k >= 10
    assert waited_inside > 5.0  # it waited at the point, in the junction
    assert turned_at is not None and turned_at < green_s + 15.0  # in the same cycle (the next green is 45 s on)
    assert oncoming_min_v_in_green > 10.0  # the stream was not slowed by the ego waiting at the point
    assert collisions(tmp_path) == []


@pytest.mark.parametrize(("origin", "before"), [("142575690#0", "142575690#0"), ("-142575690#2", "-142575690#2")])
def test_a_junction_whose_internal_lane_runs_away_from_the_path_has_no_jump(sims, tmp_path, origin, before):
    """On game/DRT the straight connection through junction 1685653005 runs 4.7 m sideways, to a
    road that starts behind the incoming one's end: SUMO's lane position of the ego's front crept
    back on that internal lane while the ego drove on, then leapt 8.4 m onto the road after it
    (an "implied speed" warning in sumo.log). The ego watches such a junction (from its lane
    track's positions) and is placed there first, on the furthest lane the front is near: from
    -142575690#2 SUMO took the road after the junction while the internal lane was nearer (an
    8.8 m leap when the nearest lane was taken for SUMO's choice)."""
    from sumo_crossroads.network import sumo_example_networks

    network = load_network(sumo_example_networks() / "DRT" / "osm.net.xml")
    p = plan(network, origin, "-142575659#2")
    assert p.route.roads[-3:] == (before, "-543074338", "-142575659#2")
    _arrives_without_a_jump(sims, tmp_path, network, p)


def test_every_turnaround_of_a_route_is_watched_past_its_last_cusp(sims, tmp_path):
    """game/DRT 142575688#2 -> -334308447#2 turns round twice, with road 143308542#13 between
    (short enough that the lane track never has the front on it). The search for turnarounds
    along the lane track ended at that road, so the last turnaround was neither given to SUMO
    late nor watched; and a multi-point turn's watch ended 10 m past the front's entry to the
    road after it, before its last cusp, where the front stands between the turnaround's arms
    and SUMO matched it back onto the road before for a step (a 6.4 m "implied speed" jump
    among 80 vehicles, seed 43). Each turnaround is watched until 10 m past its last cusp."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.driver import MpcDriver
    from sumo_crossroads.sim.ego import TURNAROUND_AFTER_M

    network = load_network(sumo_example_networks() / "DRT" / "osm.net.xml")
    p = plan(network, "142575688#2", "-334308447#2")
    driver = MpcDriver(p.path)
    track = plan_lane_track(p, network, driver.path_front_offset_m)
    assert "143308542#13" in p.edges and "143308542#13" not in track.edge_ids
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=track)
    last = len(p.edges) - 2  # 334308447#2, followed by its reverse
    assert sorted(ego._reveal_s) == [1, last]
    cusp = max(span[1] for span in ego.reverse_watch.spans)
    assert any(s0 < cusp and s1 >= cusp + TURNAROUND_AFTER_M and "334308447#2_1" in lanes
               for s0, s1, lanes, _ahead in ego._leap_watch)


def test_a_follower_keeps_clear_of_the_ego_through_a_wide_left_turn(tmp_path):
    """netgenerate rand5, -9 -> -28 among 80 vehicles, seed 3: at junction 1 the path had followed
    the internal lane's vertices, three turns at max_sharpness, and the steering rate held the ego
    to 1.3 m/s in the junction; a SUMO car turning from the same lane onto a diverging internal
    lane drove into its back. The turn sized to the lanes is driven at speed: no collision."""
    from sumo_crossroads.network import build_random
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    net = build_random(tmp_path, 5)
    out = tmp_path / "run"
    result = run_scenario(RunConfig(origin="-9", destination="-28", net=str(net), out_dir=str(out), traffic=80,
                                    seed=3, figures=False), progress=False)
    m = result.metrics
    assert m["reached_destination"] and m["collisions_ego"] == 0, collisions(out)
    inner = [k for k in json.loads((out / "plan.json").read_text())["maneuvers"] if k["junction"] == "1"]
    s = result.trajectory["s"]
    v = result.trajectory["v"][(s >= inner[0]["s_start"]) & (s <= inner[-1]["s_end"])]
    assert v.min() > 2.0  # (it was 1.3 m/s)


def test_a_car_on_the_lane_beside_clear_of_the_drifting_ego_is_not_its_leader(tmp_path):
    """game/A10KW, 151495035#2 -> 225981818#2 among 80 vehicles, seed 107: coming off a turn onto
    a 7.8 m two-lane roundabout road the ego runs 0.76 m right of its lane's centre, and it took
    bg11, standing on the lane beside 0.64 m clear of its body, for its leader (every leader on a
    lane the ego drifts towards was). It stopped 2.43 m behind it, within SUMO's minGap, where
    bg11, waiting to change into the ego's lane, took the ego for a blocking follower: both waited
    until the run ended stuck. A car beside counts only when its body comes within the margin."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    net = sumo_example_networks() / "A10KW" / "osm.net.xml"
    result = run_scenario(RunConfig(origin="151495035#2", destination="225981818#2", net=str(net),
                                    out_dir=str(tmp_path / "run"), traffic=80, seed=107, figures=False,
                                    max_time_s=90.0), progress=False)
    m = result.metrics
    assert m["collisions_ego"] == 0
    assert "bg11" not in m["stop_foes"].get("leader", [])
    assert m["ego_progress_m"] > 200.0  # (it stood at 103 m from t = 38 s on)


def test_a_dead_end_turnaround_is_seen_by_sumo_where_it_is(sims, tmp_path):
    """At a dead end the road in has no way on but the turnaround the ego takes: its followers
    cannot pass it, and SUMO is shown the ego where it is while it reverses, not held at the
    line (held, SUMO saw nothing on the road back and inserted a car at its start into the
    turning ego, on game/square's dead end bottom0). A car added at the start of the road back
    then comes into no contact with it."""
    from sumo_crossroads.network import build_dead_end
    from sumo_crossroads.sim.driver import MpcDriver

    network = load_network(build_dead_end(tmp_path, lanes=1, length_m=60.0))
    p = plan(network, "in", "out")
    assert p.path.gears == (1, -1, 1)
    driver = MpcDriver(p.path)
    sims.append(sim := start_sumo(sumo_command(network.path, tmp_path, fcd="none")))
    sim.route.add("back", ["out"])
    ego = EgoVehicle(sim, "ego", p.edges, driver, lane_track=plan_lane_track(p, network, driver.path_front_offset_m))
    steps, added, lanes_then = 0, False, None
    while ego.step() and steps < 3000:
        sim.simulationStep()
        steps += 1
        if not added and driver.speed_mps < -0.5:
            lanes_then = sim.vehicle.getLaneID("ego")
            sim.vehicle.add("car", "back", depart="now", departLane="0", departPos="0", departSpeed="0")
            added = True
    close_sumo(sim)
    sims.remove(sim)
    assert ego.arrived and added
    assert ego.body_contacts.contacts == [] and collisions(tmp_path) == [], ego.body_contacts.contacts
    assert lanes_then != "in_0", lanes_then


def _dead_end_turn(tmp_path, followers: int):
    """The ego from `in` to `out` on a one-lane dead end (a three-point turn at J1, set speed
    3 m/s), `followers` cars added behind it on `side`, one every 2 s from its 10th second, bound
    round the dead end too. Returns the ego, SUMO's log and whether a follower was in the dead
    end's junction while the ego was in its turn."""
    import sumo_crossroads
    from sumo_crossroads.network import build_dead_end

    network = load_network(build_dead_end(tmp_path, lanes=1, length_m=60.0))
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "in", "out", network=network)
        assert ego.driver.path.gears == (1, -1, 1)
        (turn,) = ego.safety.turn_crossings()
        entry, end = turn[0], ego.safety.turn_end_s(turn)
        sim.route.add("follow", ["side", "in", "out"])
        added, steps, follower_inside = 0, 0, False
        while ego.step() and steps < 4000:
            sim.simulationStep()
            steps += 1
            if added < followers and steps >= 200 and steps % 40 == 0:
                sim.vehicle.add(f"f{added}", "follow", depart="now", departLane="0", departPos="30", departSpeed="max")
                added += 1
            follower_inside |= entry <= ego.state.s < end and any(
                sim.vehicle.getLaneID(f"f{k}").startswith(":J1_") for k in range(added))
    assert ego.arrived and added == followers
    return ego, log.read_text(), follower_inside


def test_a_dead_end_turnarounds_followers_wait_behind_it_at_the_line(tmp_path):
    """Three cars follow the ego into a dead end. At a dead end the three-point turn's cusp lies
    beyond the small junction, on the road back, where the lane track has the front; it was taken
    for a turn on the road (safety.turn_crossings), SUMO was shown the ego where it is, and its
    followers turned round through the junction while the ego waited at its cusp (8.3 s here; on
    fokr_bs_demo five cars in a row drove 0.6 m into it there). Now SUMO is shown it waiting at
    the line until its turn's end: the followers stop behind it and the ego turns at once."""
    ego, text, follower_inside = _dead_end_turn(tmp_path, 3)
    assert ego.body_contacts.contacts == [] and "collision" not in text, ego.body_contacts.contacts
    assert not follower_inside
    assert ego.stopped_s.get("reverse", 0.0) < 1.0, ego.stopped_s


@pytest.mark.parametrize(("green_s", "stops"), [(22.0, False), (15.0, True)])
def test_a_dead_end_turn_at_a_light_no_one_else_crosses_needs_the_green_to_the_line_only(tmp_path, green_s, stops):
    """A light at a dead end (netconvert's, as on game/square's fringe) controls the one link
    there, which no one crosses. The multi-point turn, now a turn through that junction, had
    waited before the line for a green as long as the whole turn (the rule for a junction whose
    red gives a foe its green) and stood through the red. Now it goes while the green lasts
    until its front is over the line (green until 22 s: it arrives there at 18.5 s); where it
    does not (15 s), it stops before the line for the yellow and the red as before."""
    import sumo_crossroads
    from sumo_crossroads.network import build_dead_end

    lit = tmp_path / "lit.net.xml"
    subprocess.run([sumolib.checkBinary("netconvert"), "-s", str(build_dead_end(tmp_path, lanes=1, length_m=60.0)), "--tls.set", "J1",
                    "-o", str(lit)], check=True, capture_output=True)
    program = tmp_path / "short.add.xml"
    program.write_text('<additional><tlLogic id="J1" type="static" programID="short" offset="0">'
                       f'<phase duration="{green_s}" state="G"/><phase duration="3" state="y"/>'
                       '<phase duration="5" state="r"/></tlLogic></additional>', encoding="utf-8")
    network = load_network(lit)
    with sumo_crossroads.simulation(["-n", str(lit), "-a", str(program), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "in", "out", network=network)
        assert ego.safety.turn_crossings() and not ego.safety._light_has_foes("J1", 0)
        steps = 0
        while ego.step() and steps < 4000:
            sim.simulationStep()
            steps += 1
    assert ego.arrived
    assert (ego.stopped_s.get("light", 0.0) > 0.0) == stops, ego.stopped_s


def test_a_dead_end_turnaround_among_traffic_on_fokr_bs_demo_touches_no_one(tmp_path):
    """fokr_bs_demo, -9 -> -0.49 among 80 cars (seed 29): the route turns round at the dead end
    4.begin (a three-point turn whose cusp lies on the road back), and the five cars the ego had
    led into the dead end turned round through it at its cusp (0.6 m deep). It now arrives clean."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    net, origin, destination, seed = "fokr_bs_demo/fokr_bs.net.xml.gz", "-9", "-0.49", 29
    cfg = RunConfig(origin=origin, destination=destination, net=str(sumo_example_networks() / net),
                    out_dir=str(tmp_path / "run"), traffic=80, seed=seed, figures=False, fcd="none")
    m = run_scenario(cfg, progress=False).metrics
    assert m["reached_destination"] and m["collisions_ego"] == 0, m["ego_collisions"]


def test_a_held_turnaround_shows_sumo_the_ego_to_a_car_coming_for_the_road_it_turns_onto(tmp_path):
    """game/bs3d, 5088373#1 -> -25363135#1 among 80 cars (seed 3): the route starts with a
    three-point turn at junction 277697633, through which SUMO is shown the ego waiting at the
    line. 4 s after the ego had set off, randomTrips inserted a car 36 m before the junction on
    the road from the other side, bound straight on onto the road the ego turns onto; it saw
    nothing there and drove 1.3 m into the ego. Once such a car is as near as it brakes, plus a
    second of its speed and 10 m, SUMO is shown the ego where it is, and the car brakes behind
    it."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    cfg = RunConfig(origin="5088373#1", destination="-25363135#1", net=str(sumo_example_networks() / "bs3d" / "bs.net.xml"),
                    out_dir=str(tmp_path / "run"), traffic=80, seed=3, figures=False, fcd="none", max_time_s=60.0)
    m = run_scenario(cfg, progress=False).metrics
    assert m["collisions_ego"] == 0, m["ego_collisions"]
    assert m["ego_progress_m"] > 100.0, m["ego_progress_m"]  # (well past the turn)


def test_a_held_three_point_turn_on_drt_is_not_left_waiting_to_reverse(tmp_path):
    """game/DRT, 334308447#1 -> 142575685#1 among 80 cars (seed 47): the route turns round with a
    three-point turn in junction 664166186. Seen by SUMO on the junction's internal lane at its
    first cusp, the ego stood there 120 s waiting to reverse while bg39 was within reach of the
    way it reverses into, and the run ended stuck (a deadlock with bg39). Held at the line, the
    cars behind it wait there, and it arrives."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    cfg = RunConfig(origin="334308447#1", destination="142575685#1", net=str(sumo_example_networks() / "DRT" / "osm.net.xml"),
                    out_dir=str(tmp_path / "run"), traffic=80, seed=47, figures=False, fcd="none", max_time_s=480.0)
    m = run_scenario(cfg, progress=False).metrics
    assert m["reached_destination"] and m.get("stuck") is None, (m.get("stuck"), m["stopped_time_by_reason_s"])
    assert m["collisions_ego"] == 0, m["ego_collisions"]
    assert m["stopped_time_by_reason_s"].get("reverse", 0.0) < 30.0, m["stopped_time_by_reason_s"]


def test_a_route_that_passes_under_itself_is_not_matched_onto_its_later_pass(tmp_path):
    """game/highway, 153189987 -> 153180756 among 80 cars (seed 61): the loop ramp 201285011
    passes 3 m from the road the route ends on, 440 m further along it. Holding the whole route,
    SUMO matched the ego onto that road (a 442 m leap, "implied speed" in its log), and the car
    behind it drove into it. SUMO's route now ends before such an edge until the ego has passed
    the edges near it."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.sim.scenario import RunConfig, run_scenario

    cfg = RunConfig(origin="153189987", destination="153180756", net=str(sumo_example_networks() / "highway" / "highway.net.xml"),
                    out_dir=str(tmp_path / "run"), traffic=80, seed=61, figures=False, fcd="none")
    m = run_scenario(cfg, progress=False).metrics
    log = (tmp_path / "run" / "sumo.log").read_text(errors="replace")
    assert "'ego' moved by TraCI" not in log
    assert m["reached_destination"] and m["collisions_ego"] == 0, m["ego_collisions"]



def test_a_turn_held_while_a_light_ahead_is_looked_at_is_given_its_speed(tmp_path):
    """SUMO's picture of a multi-point-turning ego can be held at the line while the light there
    is still the next one SUMO names (game/square A0A1 -> A1A0, the light 0.2 m ahead of the
    picture). The light's look-ahead bookkeeping, unset while a light is in reach, was then
    counted down as if set, and the run ended in a TypeError at the first held step. Held there,
    the ego's speed is worked out, and its light is not (it is committed)."""
    import sumo_crossroads

    network = street_with_turnaround(tmp_path, "street_tls", "traffic_light", east_m=300.0, through=True)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0)
        sim.trafficlight.setRedYellowGreenState("J0", "r" * len(sim.trafficlight.getRedYellowGreenState("J0")))
        while not (ego.departed and ego.safety.reason == "light" and ego.v < 0.01):
            sim.simulationStep()
            assert ego.step() and sim.simulation.getTime() < 100.0
        assert sim.vehicle.getNextTLS("ego") and ego.safety._tls_far is None  # the light is in reach
        ego.safety.held_at = (sim.vehicle.getLaneID("ego"), sim.vehicle.getLanePosition("ego"))
        v = ego.safety.speed(ego.v, ego.dt, ego.state.s, ego._lane_changes)
        assert v >= 0.0 and ego.safety.reason != "light", ego.safety.reason


def test_a_multi_point_turn_at_a_light_sets_off_only_with_green_enough_to_leave_the_junction(tmp_path):
    """The three-point turn at J0, a traffic light, whose green is cut to 3 s as the ego comes
    within 5 m of the junction. A turn that went on then would still be in the junction through yellow and red
    (game/square B1B0 -> A1A0: it set off 0.9 s before yellow, stopped for the yellow as hard
    as it could, and the car behind drove into it). It waits before the line, without
    emergency braking, for a green long enough for its turn, and is never in the junction
    while its link is yellow or red."""
    import sumo_crossroads

    network = street_with_turnaround(tmp_path, "street_tls", "traffic_light", east_m=300.0, through=True)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log",
                                     "--log", str(log)]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0)
        entry, exit_ = next((c[0], c[1]) for c in ego.safety.turn_crossings() if c[2] == "J0")
        index = next(link.getTLLinkIndex() for link in network.net.getEdge("out").getConnections(network.net.getEdge("in")))
        cut, inside_on_red, light_stop = False, False, 0.0
        while sim.simulation.getTime() < 300.0 and ego.step():
            sim.simulationStep()
            state = sim.trafficlight.getRedYellowGreenState("J0")[index]
            if not cut and ego.departed and entry - ego.state.s < 5.0:
                assert state in "Gg", state  # (green as it comes up)
                sim.trafficlight.setPhaseDuration("J0", 3.0)
                cut = True
            if entry <= ego.state.s < exit_ and state not in "Gg":
                inside_on_red = True
            if ego.safety.reason == "light" and ego.v < 0.05:
                light_stop += 0.05
        assert ego.arrived and cut
        assert not inside_on_red and light_stop > 5.0, (inside_on_red, light_stop)
    assert "emergency braking" not in log.read_text(), log.read_text()


def test_a_multi_point_turn_longer_than_any_green_sets_off_as_one_begins(tmp_path):
    """The same turn where every green of its link is cut to 4 s, shorter than the turn's time
    out of the junction: waiting for a green long enough would wait for good. It sets off as a
    green begins and arrives."""
    import sumo_crossroads

    network = street_with_turnaround(tmp_path, "street_tls", "traffic_light", east_m=300.0, through=True)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0)
        index = next(link.getTLLinkIndex() for link in network.net.getEdge("out").getConnections(network.net.getEdge("in")))
        phase, cut = None, 0
        while sim.simulation.getTime() < 400.0 and ego.step():
            sim.simulationStep()
            if sim.trafficlight.getPhase("J0") != phase:
                phase = sim.trafficlight.getPhase("J0")
                if sim.trafficlight.getRedYellowGreenState("J0")[index] in "Gg":
                    sim.trafficlight.setPhaseDuration("J0", 4.0)
                    cut += 1
        assert ego.arrived and cut >= 1, ego.stopped_s


def test_a_dead_end_whose_roads_end_at_different_nodes_turns_round_without_a_jump(tmp_path):
    """A dead end E whose road in (two lanes, from node Min) and road back (one lane, to node
    Mout, where Min is) are not each other's reverse by their junctions, as where geometry nodes
    split a two-way road (sumolib's scenarios/net.net.xml); SUMO's connection between them is a
    turnaround all the same. The three-point turn's front crosses between the arms of SUMO's
    turnaround lane, and unwatched its lane position leapt 6.3 m in a step ("implied speed" in
    sumo.log). The ego turns round with no jump."""
    import sumo_crossroads

    nodes = ('<nodes><node id="W" x="-300" y="0"/><node id="Min" x="-100" y="0"/><node id="Mout" x="-100" y="0"/>'
             '<node id="E" x="0" y="0"/></nodes>')
    edges = ('<edges><edge id="a" from="W" to="Min" numLanes="2" speed="13.89"/>'
             '<edge id="in" from="Min" to="E" numLanes="2" speed="13.89"/>'
             '<edge id="out" from="E" to="Mout" numLanes="1" speed="13.89"/>'
             '<edge id="b" from="Mout" to="W" numLanes="1" speed="13.89"/></edges>')
    network = plain_network(tmp_path, "split", nodes, edges)
    net = network.net
    assert net.getEdge("in").getFromNode().getID() != net.getEdge("out").getToNode().getID()
    assert any(c.getDirection() == "t" for c in net.getEdge("in").getOutgoing()[net.getEdge("out")])
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log",
                                     "--log", str(log)]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=100.0)
        while sim.simulation.getTime() < 400.0 and not ego.arrived:
            sim.simulationStep()
            ego.step()
    assert ego.arrived
    assert "'ego' moved by TraCI" not in log.read_text(), [ln for ln in log.read_text().splitlines() if "implied" in ln]

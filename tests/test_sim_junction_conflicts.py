"""Junction conflicts as SUMO's drivers see them: a foe is one whose own link meets the ego's
(by its route, also from the lanes before a short foe lane), and where the ego's path leaves
SUMO's link (a lane change folded into the junction) it yields to the links its path meets.
Real SUMO through libsumo on networks built by netconvert in the test."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sumolib
from netbuild import body_gap_m, drive_with_stream, plain_network, unregulated_crossroads, wide_crossroads

import sumo_crossroads
from sumo_crossroads.network import build_spider, load_network
from sumo_crossroads.sim.safety import _CROSS_MARGIN_M, _OFF_LANE_M


def _tee(tmp_path, lanes: int = 1):
    """A T junction: the main road west-east (priority 2), a minor road from the south; `lanes`
    lanes each way."""
    nodes = ('<nodes><node id="W" x="-300" y="0"/><node id="E" x="300" y="0"/><node id="S" x="0" y="-300"/>'
             '<node id="J" x="0" y="0" type="priority"/></nodes>')
    edges = "<edges>" + "".join(
        f'<edge id="{e}" from="{a}" to="{b}" numLanes="{lanes}" speed="13.89" priority="{p}"/>' for e, a, b, p in (
            ("w_in", "W", "J", 2), ("w_out", "J", "W", 2), ("e_in", "E", "J", 2), ("e_out", "J", "E", 2),
            ("s_in", "S", "J", 1), ("s_out", "J", "S", 1))) + "</edges>"
    return plain_network(tmp_path, f"tee{lanes}", nodes, edges, "--no-turnarounds")


def _departed_ego(sim, network, origin: str, destination: str, depart_pos: float):
    """The ego attached on `origin` to `destination`, stepped until it has departed."""
    ego = sumo_crossroads.attach_ego(sim, "ego", origin, destination, network=network, depart_pos=depart_pos)
    while not ego.departed:
        sim.simulationStep()
        ego.step()
    return ego


def _via(sim, lane: str, to_lane: str) -> str:
    """The internal lane of the link from `lane` to `to_lane`."""
    return next(link[4] for link in sim.lane.getLinks(lane) if link[0] == to_lane)


@pytest.mark.parametrize("stream_to, yields", [("s_out", False), ("e_out", True)])
def test_a_foe_is_yielded_to_only_when_its_own_link_meets_the_egos(tmp_path, stream_to, yields):
    """The ego turns right from the minor road onto e_out; a stream on the main road from the
    west, one car every 4 s. Its lane is a foe lane of the ego's link (its straight link merges
    onto e_out), but a car of it turning right into s_out meets the ego nowhere: SUMO's drivers
    look at the foe links' vehicles only. The ego had waited 40 s for that stream as for a
    straight one."""
    network = _tee(tmp_path)
    link = network.net.getEdge("s_in").getConnections(network.net.getEdge("e_out"))[0]
    assert link.getState() == "m" and link.getDirection() == "r"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "s_in", "e_out", network=network, depart_pos=120.0)
        sim.route.add("stream", ["w_in", stream_to])
        k = drive_with_stream(sim, ego, "stream", 4.0, 80.0, 250.0)
    assert ego.arrived and k == 20
    if yields:
        assert ego.stopped_s.get("yield", 0.0) > 20.0
    else:
        assert ego.stopped_s.get("yield", 0.0) == 0.0, ego.stop_foes


def test_a_lane_change_folded_into_a_junction_yields_to_the_link_onto_its_target_lane(tmp_path):
    """SUMO connects `a` only to lane 0 of the 5 m road `r`, and only r's lane 1 turns left into
    `b`: the ego's path changes lanes inside junction J1, onto the lane the stream from `m`
    comes onto (its link and the ego's are both major, not foes to SUMO). The stream's cars come
    at 13.9 m/s from `m0` through the 65 m road `m`, further than the foe lane. The ego waits for
    a gap; it had cut in front of a stream car, which braked at 9 m/s^2 (game/A10KW's roundabout:
    a collision)."""
    nodes = ('<nodes><node id="A" x="-300" y="0"/><node id="K" x="-60" y="40"/><node id="M" x="-300" y="40"/>'
             '<node id="J1" x="0" y="0" type="priority"/><node id="J2" x="14" y="0" type="priority"/>'
             '<node id="B" x="14" y="300"/><node id="C" x="14" y="-200"/></nodes>')
    edges = ('<edges><edge id="a" from="A" to="J1" numLanes="1" speed="13.89"/>'
             '<edge id="m0" from="M" to="K" numLanes="1" speed="13.89"/>'
             '<edge id="m" from="K" to="J1" numLanes="1" speed="13.89"/>'
             '<edge id="r" from="J1" to="J2" numLanes="2" speed="13.89"/>'
             '<edge id="b" from="J2" to="B" numLanes="1" speed="13.89"/>'
             '<edge id="c" from="J2" to="C" numLanes="1" speed="13.89"/></edges>')
    connections = ('<connections><connection from="a" to="r" fromLane="0" toLane="0"/>'
                   '<connection from="m" to="r" fromLane="0" toLane="1"/>'
                   '<connection from="r" to="b" fromLane="1" toLane="0"/>'
                   '<connection from="r" to="c" fromLane="0" toLane="0"/></connections>')
    network = plain_network(tmp_path, "fold", nodes, edges, "--no-turnarounds", connections=connections)
    assert network.net.getEdge("r").getLength() < 10.0
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=230.0)
        track = ego.lane_track
        # SUMO's link goes to r_0; the path is on r_1 after the junction
        assert [lane for lane in track.lane_ids if lane.startswith("r_")] == ["r_1"]
        sim.route.add("stream", ["m0", "m", "r", "b"])
        k = drive_with_stream(sim, ego, "stream", 6.0, 60.0, 250.0)
    text = log.read_text()
    assert ego.arrived and k == 10
    assert ego.stopped_s.get("yield", 0.0) > 5.0
    assert "emergency braking" not in text and "collision" not in text, text


@pytest.mark.parametrize("standing_at_m, passes", [(30.0, True), (10.0, False)])
def test_a_vehicle_standing_on_a_parting_lane_behind_the_ego_is_not_waited_for(tmp_path, standing_at_m, passes):
    """A wide crossroads (radius 30 m): the ego turns left from WC, waits at its internal
    waiting point for an oncoming stream; a car from the same lane stands on the straight
    internal lane, which SUMO names a foe of the left turn's part after the point. Standing there
    for MUTUAL_WAIT_S, its body clear of the ego's way on, it waits for the ego (game/DRT: both
    waited until the run ended stuck): the ego goes once the stream has passed. Standing 10 m in,
    where its body is within 0.7 m of the ego's way, it is still waited for, before the line."""
    network = wide_crossroads(tmp_path, 30, 1)
    straight = network.net.getEdge("WC").getConnections(network.net.getEdge("CE"))[0].getViaLaneID()
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "WC", "CN", network=network, depart_pos=60.0, stuck_after_s=60.0)
        sim.route.add("oncoming", ["EC", "CW"])
        sim.route.add("straight", ["WC", "CE"])
        k, waited_at_point, entered = 0, False, False
        while sim.simulation.getTime() < 300.0:
            t = sim.simulation.getTime()
            if t < 60.0 and round(t * 20) % 50 == 0:  # one every 2.5 s
                sim.vehicle.add(f"o{k}", "oncoming", depart="now", departSpeed="max")
                k += 1
            if t == 2.0:
                sim.vehicle.add("s", "straight", depart="now", departPos="20", departSpeed="0")
                sim.vehicle.setSpeedMode("s", 0)
                sim.vehicle.setSpeed("s", 0.0)
                sim.simulationStep()
                sim.vehicle.moveTo("s", straight, standing_at_m)
            sim.simulationStep()
            if not ego.step():
                break
            inside = ego.departed and not ego.arrived and ego.stuck is None and sim.vehicle.getLaneID("ego").startswith(":")
            entered |= inside
            waited_at_point |= inside and ego.safety.reason == "yield"
        left = network.net.getEdge("WC").getConnections(network.net.getEdge("CN"))[0].getViaLaneID()
        after_point = sim.lane.getLinks(left)[0][4]
        assert after_point and straight in sim.lane.getInternalFoes(after_point)
    assert "collision" not in log.read_text()
    if passes:
        assert ego.arrived and ego.stuck is None and waited_at_point
    else:
        # it waits before the line (it had crept over it while braking for `s` and, on the
        # internal lane, taken itself for committed)
        assert not ego.arrived and ego.stuck["foe"] == "s" and not entered


def test_at_an_unregulated_junction_the_ego_yields_to_the_traffic_merging_onto_its_lane(tmp_path):
    """An unregulated junction (SUMO arbitrates nothing there: no link is a foe of another, its
    drivers do not brake for the ego) where road `m` merges onto the ego's `b`; a stream on m,
    one car every 6 s from 65 m and more back. The ego yields to it; it had driven in and a stream car
    braked at 9 m/s^2 and drove into it (netgenerate's spider centre, 1 run of 54)."""
    nodes = ('<nodes><node id="A" x="-300" y="0"/><node id="K" x="-60" y="60"/><node id="M" x="-300" y="60"/>'
             '<node id="J" x="0" y="0" type="unregulated"/><node id="E" x="300" y="0"/></nodes>')
    edges = ('<edges><edge id="a" from="A" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="m0" from="M" to="K" numLanes="1" speed="13.89"/>'
             '<edge id="m" from="K" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="b" from="J" to="E" numLanes="1" speed="13.89"/></edges>')
    network = plain_network(tmp_path, "merge", nodes, edges, "--no-turnarounds")
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        assert sim.lane.getFoes("a_0", "b_0") == () and sim.lane.getFoes("m_0", "b_0") == ()
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=240.0)
        sim.route.add("stream", ["m0", "m", "b"])
        k = drive_with_stream(sim, ego, "stream", 6.0, 60.0, 250.0)
    text = log.read_text()
    assert ego.arrived and k == 10
    assert ego.stopped_s.get("yield", 0.0) > 5.0
    assert "emergency braking" not in text and "collision" not in text, text


@pytest.mark.parametrize("every_s, crosses_in_stream", [(10.0, True), (5.0, False)])
def test_at_an_unregulated_junction_a_crossing_stream_is_yielded_to_until_the_egos_back_has_crossed_its_path(
        tmp_path, every_s, crosses_in_stream):
    """An unregulated crossroads (its drivers brake for no one in it): the ego goes straight
    across a stream from the north, one car every `every_s` s at 13.9 m/s. A crossing car does
    not follow the ego onto its lane: it is due only until the ego's back has cleared its path,
    not until it could follow the ego at SUMO's secure gap, and a car past the ego's path on
    its internal lane is no longer waited for. A gap of 10 s is then enough (the ego had waited
    for the end of any stream with gaps up to 14 s at least, as at netgenerate's spider centre,
    93 s); one of 5 s is not."""
    network = unregulated_crossroads(tmp_path)
    log = tmp_path / "sumo.log"
    stream_until = 120.0
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        via = next(link[4] for link in sim.lane.getLinks("a_0") if link[0] == "b_0")
        assert sim.lane.getFoes("a_0", "b_0") == () and sim.lane.getInternalFoes(via) == ()
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)  # the stream's gaps stay every_s
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=240.0)
        sim.route.add("stream", ["n", "s"])
        on_b: list[float] = []

        def note_crossed(t):
            if not on_b and sim.vehicle.getRoadID("ego") == "b":
                on_b.append(t)

        drive_with_stream(sim, ego, "stream", every_s, stream_until, 300.0, note_crossed)
    text = log.read_text()
    assert ego.arrived and on_b
    assert "emergency braking" not in text and "collision" not in text, text
    if crosses_in_stream:
        assert on_b[0] < 40.0 and ego.stopped_s.get("yield", 0.0) > 0.0
    else:
        assert on_b[0] > stream_until


@pytest.mark.parametrize("t_insert", [5.0, 6.0])
def test_a_foe_crossing_the_junction_before_its_lane_is_seen_coming(tmp_path, t_insert):
    """The stream road `n` to the unregulated crossroads J comes from junction K (radius 25 m),
    whose internal lanes are 43-53 m long: a car crossing K is on its way to J. One car, timed to
    be on K's internal lane when the ego reaches J's line. The ego yields to it there; the lanes
    before a foe lane were looked along without the internal lanes between, so the ego took J
    for clear and the car drove through it (no collision in SUMO's log: the internal lanes of an
    unregulated junction are no foes; netgenerate's spider centre, its ring junctions before)."""
    nodes = ('<nodes><node id="W" x="-300" y="0"/><node id="E" x="300" y="0"/><node id="N0" x="150" y="60"/>'
             '<node id="K" x="0" y="60" type="priority" radius="25"/><node id="X" x="-150" y="60"/>'
             '<node id="S" x="0" y="-300"/><node id="J" x="0" y="0" type="unregulated"/></nodes>')
    edges = ('<edges><edge id="a" from="W" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="b" from="J" to="E" numLanes="1" speed="13.89"/>'
             '<edge id="n0" from="N0" to="K" numLanes="1" speed="13.89"/>'
             '<edge id="n" from="K" to="J" numLanes="1" speed="13.89"/>'
             '<edge id="s" from="J" to="S" numLanes="1" speed="13.89"/>'
             '<edge id="x" from="K" to="X" numLanes="1" speed="13.89"/></edges>')
    network = plain_network(tmp_path, "bend", nodes, edges, "--no-turnarounds")
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        via = next(link[4] for link in sim.lane.getLinks("n0_0") if link[0] == "n_0")
        assert sim.lane.getLength(via) > 40.0
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=240.0)
        sim.route.add("stream", ["n0", "n", "s"])
        gap, yielded_on_k = math.inf, False
        while sim.simulation.getTime() < 200.0:
            if sim.simulation.getTime() == t_insert:
                sim.vehicle.add("c", "stream", depart="now", departSpeed="max")
            sim.simulationStep()
            if not ego.step():
                break
            if "c" in sim.vehicle.getIDList():
                gap = min(gap, body_gap_m(sim, "ego", "c"))
                yielded_on_k |= ego.safety.reason == "yield" and ego.safety.foe == "c" and \
                    sim.vehicle.getLaneID("c") == via
    assert ego.arrived and yielded_on_k
    assert gap > 1.0, gap


def test_a_foe_due_just_after_the_ego_set_off_from_the_line_is_yielded_to_without_emergency_braking(tmp_path):
    """The ego waits on the minor road of a T junction for a car on the main road, 0.3 m before
    the line; the moment it sets off, another car appears on the main road, due. It stops again
    by the line at its decel and lets that car pass. It had braked at its emergency decel to stop
    0.3 m before the line with 0.1 m left (the Fig. 1 soak: 25 such warnings in 100 runs)."""
    network = _tee(tmp_path)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "s_in", "e_out", network=network, depart_pos=260.0)
        sim.route.add("main", ["w_in", "e_out"])
        sim.vehicle.add("c0", "main", depart="now", departPos="120", departSpeed="max")
        stood, added, entered_before_c1 = False, False, False
        while sim.simulation.getTime() < 200.0:
            sim.simulationStep()
            if not ego.step():
                break
            v = sim.vehicle.getSpeed("ego")
            stood |= v == 0.0 and ego.safety.reason == "yield"
            if stood and not added and v >= 0.5:  # setting off: a car appears, due
                sim.vehicle.add("c1", "main", depart="now", departPos="250", departSpeed="max")
                added = True
            if added and "c1" in sim.vehicle.getIDList() and sim.vehicle.getRoadID("c1") == "w_in":
                entered_before_c1 |= sim.vehicle.getLaneID("ego").startswith(":")
    text = log.read_text()
    assert added and ego.arrived and not entered_before_c1
    assert "Vehicle 'ego' performs emergency braking" not in text, text


@pytest.mark.parametrize("car_after_s", [0.0, 2.0, 4.0, 6.0])
def test_an_internal_lane_drawn_across_the_egos_that_sumo_makes_no_foe_is_yielded_to(tmp_path, car_after_s):
    """game/bs3d's light cluster_104171179_...: the two opposite left turns' parts after their
    waiting points (_22 and _26) are drawn crossing, but SUMO makes them no foes (netconvert
    lets opposite left turns pass each other), so neither its car nor its collision check heeds
    the ego there. Both turns on 'g', a car coming for the opposite turn: the ego yields to it
    and no body touches the other's (a car had driven 2.1 m into the ego)."""
    from sumo_crossroads.network import load_network, sumo_example_networks

    junction = "cluster_104171179_28142770_28298581_28298587"
    network = load_network(sumo_example_networks() / "bs3d" / "bs.net.xml")
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        state = ["r"] * len(sim.trafficlight.getRedYellowGreenState(junction))
        state[8] = state[18] = "g"  # 166445405_1 and 4314834#3_1 turning left, opposite each other
        sim.trafficlight.setRedYellowGreenState(junction, "".join(state))
        inner = [f":{junction}_{i}_0" for i in (8, 22, 18, 26)]
        assert inner[1] not in sim.lane.getInternalFoes(inner[3]) and inner[3] not in sim.lane.getInternalFoes(inner[1])
        ego = sumo_crossroads.attach_ego(sim, "ego", "4314834#3", "23207363#0", network=network, stuck_after_s=60.0)
        sim.route.add("opposite", ["166445405", "30425847#0"])
        gap, added = math.inf, False
        while sim.simulation.getTime() < 120.0:
            if not added and sim.simulation.getTime() >= car_after_s:
                sim.vehicle.add("car", "opposite", depart="now", departLane="1", departPos="10", departSpeed="max")
                added = True
            sim.simulationStep()
            if not ego.step():
                break
            if ego.departed and "car" in sim.vehicle.getIDList():
                gap = min(gap, body_gap_m(sim, "ego", "car"))
    assert ego.arrived and ego.body_contacts.contacts == []
    assert gap > 0.3
    assert "collision" not in log.read_text()


def test_at_a_waiting_point_drawn_on_the_oncoming_path_the_ego_waits_with_its_body_clear_of_it(tmp_path):
    """netconvert puts a left turn's internal waiting point half a vehicle's width
    (--internal-junctions.vehicle-width) before the crossing of the centre lines; built with 0
    it is on the oncoming lane's centre line, as game/bs3d's 269964106 has it (cars on the
    oncoming lane drove into the ego waiting 1 m before the point). The ego waits where its body
    keeps 1.3 m from the oncoming paths' centre lines: 0.4 m from an oncoming car's side (it
    had come within 0.12 m)."""
    network = wide_crossroads(tmp_path, 20, 2, "--internal-junctions.vehicle-width", "0")
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "WC", "CN", network=network, depart_pos=100.0, stuck_after_s=60.0)
        sim.route.add("oncoming", ["EC", "CW"])
        gap, waited, k = math.inf, False, 0
        while sim.simulation.getTime() < 200.0:
            t = sim.simulation.getTime()
            if t < 40.0 and round(t * 20) % 60 == 0:  # one every 3 s on the inner lane
                sim.vehicle.add(f"o{k}", "oncoming", depart="now", departLane="1", departSpeed="max")
                k += 1
            sim.simulationStep()
            if not ego.step():
                break
            if ego.departed:
                waited |= sim.vehicle.getLaneID("ego").startswith(":") and sim.vehicle.getSpeed("ego") == 0.0
                gap = min([gap] + [body_gap_m(sim, "ego", v) for v in sim.vehicle.getIDList() if v[0] == "o"])
    assert ego.arrived and waited
    assert gap > 0.3
    assert "collision" not in log.read_text()


def test_a_car_whose_back_has_cleared_the_egos_way_in_the_junction_no_longer_holds_it(tmp_path):
    """On a wide priority crossroads (radius 25 m) the ego turns left from the minor road SC onto
    CW across the main road's eastbound link (WC -> CE). A car on that link's internal lane holds the ego until its back has passed
    where that lane crosses the ego's internal lane, by the ego's half width and margins; then,
    moving, it drives on away from the ego's way and the ego need not wait until it has left the junction
    (SUMO's drivers do not: on game/bs3d the ego stood 1.5 s longer for each car crossing in
    front of it). The crossing point is checked against a segment intersection of the two
    centre lines."""
    network = wide_crossroads(tmp_path, 25, 1)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "SC", "CW", 20.0)
        via, crossing = _via(sim, "SC_0", "CW_0"), _via(sim, "WC_0", "CE_0")
        assert crossing in sim.lane.getInternalFoes(via)
        mine = np.asarray(sim.lane.getShape(via), float)
        theirs = np.asarray(sim.lane.getShape(crossing), float)
        hit = None  # how far along the crossing lane the centre lines meet [m]
        along = 0.0
        for a, b in zip(theirs[:-1], theirs[1:]):
            for c, d in zip(mine[:-1], mine[1:]):
                den = (b - a)[0] * (d - c)[1] - (b - a)[1] * (d - c)[0]
                if abs(den) > 1e-9:
                    t = ((c - a)[0] * (d - c)[1] - (c - a)[1] * (d - c)[0]) / den
                    u = ((c - a)[0] * (b - a)[1] - (c - a)[1] * (b - a)[0]) / den
                    if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0 and hit is None:
                        hit = along + t * float(np.hypot(*(b - a)))
            along += float(np.hypot(*(b - a)))
        assert hit is not None
        sim.route.add("through", ["WC", "CE"])
        sim.vehicle.add("car", "through", depart="now", departSpeed="5")
        sim.simulationStep()
        sim.vehicle.setSpeedMode("car", 0)
        sim.vehicle.setSpeed("car", 5.0)
        length = sim.vehicle.getLength("car")
        held = []
        for back in np.arange(0.0, sim.lane.getLength(crossing) - length, 0.5):
            sim.vehicle.moveTo("car", crossing, float(back + length))
            sim.simulationStep()
            ego.step()
            held.append((float(sim.vehicle.getLanePosition("car")) - length,
                         not ego.safety._past_ego_way("car", crossing, via)))
        cleared = min(b for b, h in held if not h)
        assert all(h for b, h in held if b < cleared) and not any(h for b, h in held if b >= cleared)
        # the ego's half width across (at most doubled where they cross at a slant) and the
        # margins beyond the crossing, within one 0.5 m sample
        width = sim.vehicle.getWidth("ego")
        assert hit + 0.5 * width <= cleared <= hit + width + _CROSS_MARGIN_M + _OFF_LANE_M + 0.5


def test_the_ego_is_never_a_foe_of_its_own(tmp_path):
    """The lanes looked along for a foe lane's vehicles (safety._lanes_before) may hold the ego
    itself (game/A10KW: a route out round a roundabout and back through the same junctions): it had found itself due,
    waited for itself and ended stuck in a "deadlock" with foe "ego". A car on that lane taking
    the same link is found."""
    network = _tee(tmp_path)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "w_in", "e_out", 200.0)
        via = _via(sim, "w_in_0", "e_out_0")
        assert ego.safety._foe_coming("w_in_0", (via,), 60.0, False) is None
        sim.route.add("same", ["w_in", "e_out"])
        sim.vehicle.add("car", "same", depart="now", departPos="100", departSpeed="10")
        sim.simulationStep()
        ego.step()
        assert ego.safety._foe_coming("w_in_0", (via,), 60.0, False) == "car"


def test_a_foe_beyond_ring_junctions_is_counted_as_far_as_it_is(tmp_path):
    """spider6x3: the lanes looked along for a car coming to the centre on B6A1_1
    (safety._lanes_before) are each as far from that lane's end as the shortest way along
    SUMO's lanes is long, the ring junctions' internal lanes (22.8 m) included (Dijkstra over
    sumolib's connections). They had been left out: a car two ring junctions back was taken
    to be 46 m nearer than it was, and the ego waited at the centre for it. The due test
    reaches a car there within a horizon that reaches its real distance, not within a shorter one."""
    import networkx as nx

    path = build_spider(tmp_path, 6, 3)
    net = sumolib.net.readNet(str(path), withInternal=True)
    graph = nx.DiGraph()  # lane -> the lane it leads to, weighed by the way from its end to that lane's end
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            for con in lane.getOutgoing():
                way, via = con.getToLane().getLength(), con.getViaLaneID()
                while via:  # the internal lane, and its part after an internal junction
                    way += net.getLane(via).getLength()
                    via = next((o.getViaLaneID() for o in net.getLane(via).getOutgoing()
                                if o.getToLane() == con.getToLane()), "")
                graph.add_edge(lane.getID(), con.getToLane().getID(), weight=way)
    to_end = nx.single_source_dijkstra_path_length(graph.reverse(), "B6A1_1")
    network = load_network(path)
    with sumo_crossroads.simulation(["-n", str(path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "B2A1", "A1B5", 20.0)
        offsets = dict(ego.safety._lanes_before("B6A1_1")[0])
        roads = [lane for lane in offsets if lane[0] != ":"]
        assert "C6B6_1" in roads and len(roads) >= 4
        for lane in roads:
            assert offsets[lane] == pytest.approx(to_end[lane], abs=0.01), lane
        sim.route.add("in", ["C6B6", "B6A1", "A1B3"])
        sim.vehicle.add("car", "in", depart="now", departLane="1", departPos="10", departSpeed="10")
        sim.simulationStep()
        ego.step()
        car_m = to_end["C6B6_1"] + net.getEdge("C6B6").getLength() - sim.vehicle.getLanePosition("car")
        ring = to_end["C6B6_1"] - net.getEdge("B6A1").getLength()  # the ring junction's internal lane
        assert ring > 20.0
        speed = sim.vehicle.getSpeed("car")
        crossing = tuple(sim.lane.getInternalFoes(_via(sim, "B2A1_0", "A1B5_0")))

        def horizon(d: float) -> float:  # the due test's reach: 1.2 times its speed, plus 3 m
            return (d - 3.0) / (1.2 * speed)
        assert ego.safety._foe_coming("B6A1_1", crossing, horizon(car_m - ring + 2.0), False) is None
        assert ego.safety._foe_coming("B6A1_1", crossing, horizon(car_m + 1.0), False) == "car"


@pytest.mark.parametrize("car_from_m", [110.0, 140.0])
def test_a_car_that_must_change_onto_a_foe_lane_is_yielded_to(tmp_path, car_from_m):
    """The main road's one lane `u` leads onto lane 0 of the short two-lane `f`, whose lane 0
    only turns right, away from the ego; a car going straight on must change onto lane 1, the
    foe lane, within f's 40 m. Coming on u, it is on no lane before the foe lane, and it had not
    been seen until it had changed: the ego went and the car passed 2.4 m in front of it (on
    spider6x3 such a car drove into the ego). The ego now waits for it, at the line."""
    nodes = ('<nodes><node id="A" x="-400" y="0"/><node id="M" x="-40" y="0" type="priority"/>'
             '<node id="J" x="0" y="0" type="priority"/><node id="E" x="200" y="0"/><node id="S" x="0" y="-200"/>'
             '<node id="N" x="0" y="200"/></nodes>')
    edges = "<edges>" + "".join(
        f'<edge id="{e}" from="{a}" to="{b}" numLanes="{n}" speed="13.89" priority="{p}"/>' for e, a, b, n, p in (
            ("u", "A", "M", 1, 2), ("f", "M", "J", 2, 2), ("fe", "J", "E", 1, 2), ("sj", "S", "J", 1, 1),
            ("jn", "J", "N", 1, 1), ("js", "J", "S", 1, 1))) + "</edges>"
    connections = ('<connections><connection from="u" to="f" fromLane="0" toLane="0"/>'
                   '<connection from="f" to="js" fromLane="0" toLane="0"/>'
                   '<connection from="f" to="fe" fromLane="1" toLane="0"/>'
                   '<connection from="sj" to="jn" fromLane="0" toLane="0"/></connections>')
    network = plain_network(tmp_path, "change", nodes, edges, "--no-turnarounds", connections=connections)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "sj", "jn", network=network, depart_pos=140.0, stuck_after_s=60.0)
        sim.route.add("through", ["u", "f", "fe"])
        sim.vehicle.add("car", "through", depart="now", departPos=str(car_from_m), departSpeed="max")
        gap, lanes = math.inf, set()
        while sim.simulation.getTime() < 120.0:
            sim.simulationStep()
            if not ego.step():
                break
            if "car" in sim.vehicle.getIDList():
                lanes.add(sim.vehicle.getLaneID("car"))
                if ego.departed:
                    gap = min(gap, body_gap_m(sim, "ego", "car"))
    assert {"u_0", "f_1"} <= lanes  # it came along u and changed onto the foe lane
    assert ego.arrived and "car" in ego.stop_foes.get("yield", set())
    assert gap > 5.0


def test_a_car_standing_on_an_internal_lane_the_egos_front_swings_over_is_waited_for(tmp_path):
    """fokr_bs_demo's junction 38: the ego turns right from -2.10's lane 3 through :38_13_0 and
    :38_45_0; its front swings 1.85 m out over them, onto :38_13_1, the right turn from the lane
    beside, which SUMO makes no foe (the two turn side by side). A car stands there: the ego
    waits until it has gone, and SUMO has the ego on its own internal lanes all through (it
    had it on :38_13_1, then leapt 19.8 m back, an "implied speed" warning) while the ego
    drove 0.23 m into the car."""
    from sumo_crossroads.network import load_network, sumo_example_networks
    from sumo_crossroads.sim.contact import body_corners, separation_m

    network = load_network(sumo_example_networks() / "fokr_bs_demo" / "fokr_bs.net.xml.gz")
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        state = list(sim.trafficlight.getRedYellowGreenState("38"))
        state[13] = state[14] = "G"  # -2.10_3 and -2.10_4 turning right
        sim.trafficlight.setRedYellowGreenState("38", "".join(state))
        sim.trafficlight.setPhaseDuration("38", 1000.0)
        assert ":38_13_1" not in sim.lane.getInternalFoes(":38_45_0")
        ego = sumo_crossroads.attach_ego(sim, "ego", "-2.10", "5", network=network, stuck_after_s=80.0)
        assert ego.plan.lane_plan.junctions[0].from_lane == 3
        sim.route.add("beside", ["-2.10", "5"])
        sim.vehicle.add("car", "beside", depart="0", departLane="4", departPos="5", departSpeed="0")
        stopped, gap, lanes = None, math.inf, set()
        while sim.simulation.getTime() < 120.0:
            sim.simulationStep()
            t = sim.simulation.getTime()
            if "car" in sim.vehicle.getIDList():
                if stopped is None and sim.vehicle.getLaneID("car") == ":38_13_1" and sim.vehicle.getLanePosition("car") >= 12.0:
                    sim.vehicle.setSpeed("car", 0.0)
                    stopped = t
                elif stopped is not None and t > stopped + 30.0:
                    sim.vehicle.setSpeed("car", -1.0)
            if not ego.step():
                break
            if ego.departed:
                lanes.add(sim.vehicle.getLaneID("ego"))
                if "car" in sim.vehicle.getIDList():  # (the ego's real front: SUMO is told one nearer its lane)
                    ego_body = body_corners(*ego.front_xy, sim.vehicle.getAngle("ego"), ego.body.length_m, ego.body.width_m)
                    x, y = sim.vehicle.getPosition("car")
                    car_body = body_corners(x, y, sim.vehicle.getAngle("car"), sim.vehicle.getLength("car"),
                                            sim.vehicle.getWidth("car"))
                    gap = min(gap, separation_m(ego_body, car_body))
    text = log.read_text()
    assert stopped is not None and ego.arrived and ego.body_contacts.contacts == []
    assert gap > 0.3 and ego.stopped_s.get("yield", 0.0) > 20.0
    assert ":38_13_1" not in lanes and ":38_45_0" in lanes
    assert "collision" not in text and "implied speed" not in text, text


def test_a_car_beside_that_turns_away_from_the_egos_turn_is_not_waited_for(tmp_path):
    """The ego turns right from the main road's lane 0 while a car comes up on lane 1 beside it
    to turn left. The front's swing in a turn reaches over the lane beside, and a vehicle coming
    up there is yielded to, unless its own link keeps 1.5 m clear of the ego's body through the
    junction: this one turns away. The ego had stopped for it at the line (game/cross: on green,
    and then waited out the green for the turns merging onto its lane). It drives on, clear of
    the car."""
    network = wide_crossroads(tmp_path, 8, 2)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log",
                                     "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "WC", "CS", network=network, depart_pos=100.0, stuck_after_s=60.0)
        assert ego.plan.lane_plan.junctions[0].from_lane == 0
        sim.route.add("left", ["WC", "CN"])
        reasons, gap = set(), math.inf
        while sim.simulation.getTime() < 150.0:
            if abs(sim.simulation.getTime() - 6.0) < 1e-6:  # behind the ego as it comes to the line
                sim.vehicle.add("car", "left", depart="now", departLane="1", departPos="60", departSpeed="10")
            sim.simulationStep()
            if not ego.step():
                break
            if ego.departed:
                reasons.add((ego.safety.reason, ego.safety.foe))
                if "car" in sim.vehicle.getIDList():
                    gap = min(gap, body_gap_m(sim, "ego", "car"))
    assert ego.arrived and ego.body_contacts.contacts == []
    assert ("yield", "car") not in reasons and "yield" not in ego.stopped_s
    assert gap > 0.5


def test_a_front_swung_out_beyond_sumos_road_is_kept_on_its_internal_lane(tmp_path):
    """netgenerate's spider (5 arms, 2 rings), the route B1C1 -> C2C1, planned with the check of
    a path's distance from its internal lanes relaxed to 8 m (PlannerParams.max_via_deviation_m):
    its left turn from C1C2 onto C2B2 is then the corner turn, shifted for the right turn at the
    route's second pass through C2, and swings the front up to 5 m out from its internal lanes
    (:C2_2_0, then :C2_8_0), as the planner had planned it. SUMO takes a vehicle
    whose offset from its lane is half their widths or more (here 2.5 m) off the road, where no
    follower sees it (one drove into it). The ego is placed with the front moved back to 0.2 m
    within that wherever a move of 1 m at most does it: in every such step SUMO has the ego on
    the lane track's internal lane, and it is off the road only where the move would be longer."""
    from sumo_crossroads.geometry.polyline import nearest_point
    from sumo_crossroads.network import build_spider, load_network
    from sumo_crossroads.planning import PlannerParams

    network = load_network(build_spider(tmp_path, arms=5, circles=2))
    planner = PlannerParams(max_via_deviation_m=8.0)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "B1C1", "C2C1", network=network, planner=planner)
        kept = off = 0
        placed = None  # the lane track's lane at the front just placed and its offset from it
        while sim.simulation.getTime() < 100.0:  # (C2 is passed first at about 80-86 s)
            sim.simulationStep()  # (the placement takes effect here)
            if placed is not None:
                lane, offset = placed
                limit = 0.5 * (sim.lane.getWidth(lane) + 1.8)
                if limit - 0.2 < offset <= limit + 0.8:
                    assert sim.vehicle.getLaneID("ego") == lane, (sim.simulation.getTime(), offset)
                    kept += 1
                elif offset > limit + 0.8:
                    off += 1
            if not ego.step():
                break
            track = ego.lane_track
            lane = track.lane_ids[track.index_at(ego.state.s)]
            placed = None
            if ego.departed and lane.startswith(":"):
                offset, _foot = nearest_point(np.asarray(sim.lane.getShape(lane), float)[:, :2], np.asarray(ego.front_xy))
                placed = (lane, offset)
    assert kept >= 10 and off > 0


def _one_car_as_the_ego_comes(sim, ego, ego_roads, car, car_back_m: float, inside_m: float | None = None
                              ) -> tuple[float, bool]:
    """Step SUMO and the ego until it arrives (150 s at most), adding one car on route car[0] at
    its maximum speed, on lane car[1] `car_back_m` before its end, when the ego is 6 m before the
    end of its road ego_roads[0] (with `inside_m`: when its front is that far along its internal
    lane in the junction): (the least gap between their bodies, whether the car was on its road
    after the junction, car[2], before the ego was on ego_roads[1])."""
    (before, after), (route, lane, exit_road) = ego_roads, car
    ego_length, car_length = sim.lane.getLength(f"{before}_0"), sim.lane.getLength(lane)
    added, gap, car_passed_first = False, math.inf, False

    def due_to_add() -> bool:
        if inside_m is not None:
            return sim.vehicle.getLaneID("ego")[:1] == ":" and sim.vehicle.getLanePosition("ego") >= inside_m
        return sim.vehicle.getRoadID("ego") == before and ego_length - sim.vehicle.getLanePosition("ego") < 6.0

    while sim.simulation.getTime() < 150.0:
        if not added and due_to_add():
            sim.vehicle.add("c", route, depart="now", departLane=lane.rsplit("_", 1)[1],
                            departPos=str(car_length - car_back_m), departSpeed="max")
            added = True
        sim.simulationStep()
        if not ego.step():
            break
        if "c" in sim.vehicle.getIDList():
            gap = min(gap, body_gap_m(sim, "ego", "c"))
            car_passed_first |= sim.vehicle.getRoadID("c") == exit_road and sim.vehicle.getRoadID("ego") != after
    assert added
    return gap, car_passed_first


def _assert_passed_or_yielded(ego, log, gap: float, car_passed_first: bool, yields: bool) -> None:
    """The ego arrived after the car had passed, with no collision or emergency braking in SUMO's
    log and its body more than 1 m from the car's; it yielded (stood more than 1 s) or did not
    stop at all."""
    text = log.read_text()
    assert ego.arrived and car_passed_first
    assert "collision" not in text and "emergency braking" not in text, text
    assert gap > 1.0, gap
    if yields:
        assert ego.stopped_s.get("yield", 0.0) > 1.0, ego.stopped_s
    else:
        assert ego.stopped_s.get("yield", 0.0) == 0.0, ego.stopped_s


@pytest.mark.parametrize("car_back_m, yields", [(40.0, False), (120.0, True)])
def test_a_foe_that_will_have_passed_before_the_ego_comes_into_its_way_is_not_waited_for(tmp_path, car_back_m, yields):
    """A wide unregulated crossroads (radius 25 m): the ego goes straight across, and the road
    from the north crosses its path halfway, 25 m on. One car at 13.9 m/s, `car_back_m` before
    its line when the ego is 6 m before its own. From 40 m back the car has passed the ego's
    path before the ego could be there (at 0.8 of its speed, with the yield margin), and the ego
    drives on as SUMO's drivers do, by the foe's leave time: it had stopped at the line for any
    car due before its back had cleared the crossing (netgenerate's spider centre, a 30 m wide
    junction crossed at 3 m/s: 2.3 times SUMO's driver's time). From 120 m back the car comes
    while the ego is in its way: the ego yields."""
    network = unregulated_crossroads(tmp_path, radius_m=25.0)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        via = next(link[4] for link in sim.lane.getLinks("a_0") if link[0] == "b_0")
        assert sim.lane.getLength(via) > 45.0 and sim.lane.getFoes("a_0", "b_0") == ()
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=200.0)
        sim.route.add("stream", ["n", "s"])
        gap, car_passed_first = _one_car_as_the_ego_comes(sim, ego, ("a", "b"), ("stream", "n_0", "s"), car_back_m)
    _assert_passed_or_yielded(ego, log, gap, car_passed_first, yields)


@pytest.mark.parametrize("car_back_m, yields", [(80.0, True), (150.0, False)])
def test_in_a_junction_where_no_one_yields_the_ego_stops_before_a_way_a_car_comes_into_after_it_set_off(
        tmp_path, car_back_m, yields):
    """The wide unregulated crossroads: the ego has set off across it with no car in sight, and
    is 3 m into the junction when a car is inserted on the road from the north, `car_back_m`
    before its line at 13.9 m/s (randomTrips on a network without fringe inserts cars at their
    top speed inside the map: on spider6x3 one was, 50 m before the centre, 1.3 s after the ego
    had set off, and drove into it). SUMO's drivers there brake for no one. From 80 m back the
    car reaches the ego's way, 22 m ahead of the ego, before the ego's back could clear it: the
    ego stops short of it and lets the car pass. From 150 m back the car comes after the ego has
    cleared its way, and the ego does not stop."""
    network = unregulated_crossroads(tmp_path, radius_m=25.0)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=200.0)
        sim.route.add("stream", ["n", "s"])
        gap, car_passed_first = _one_car_as_the_ego_comes(sim, ego, ("a", "b"), ("stream", "n_0", "s"), car_back_m,
                                                          inside_m=3.0)
    if yields:
        _assert_passed_or_yielded(ego, log, gap, car_passed_first, yields)
    else:
        text = log.read_text()
        assert ego.arrived and gap > 1.0, gap
        assert "collision" not in text and ego.stopped_s.get("yield", 0.0) == 0.0, ego.stopped_s


def test_in_a_junction_where_no_one_yields_the_ego_drives_on_where_stopping_would_leave_it_in_a_cars_way(tmp_path):
    """An unregulated crossroads of two-way roads (radius 20 m); the ego goes straight across
    from the west and is 8 m in, within the way of the left turn from the south, when a car
    comes from the north, due in the southbound way 10 m ahead: the ego would stop short of
    it (`_inside_speed`). With a car also coming from the south to turn left, which would come
    into the way the ego stands in while it waited, it drives on instead."""
    network = wide_crossroads(tmp_path, 20.0, 1, junction_type="unregulated")
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "WC", "CE", network=network, depart_pos=100.0)
        safety = ego.safety
        while not (sim.vehicle.getLaneID("ego").startswith(":C") and sim.vehicle.getLanePosition("ego") >= 8.0):
            sim.simulationStep()
            assert ego.step()
        lane = sim.vehicle.getLaneID("ego")
        assert safety._inside_speed(ego.v, math.inf, lane) is None  # nothing is coming
        sim.route.add("south", ["NC", "CS"])
        sim.route.add("left", ["SC", "CW"])
        sim.vehicle.add("sb", "south", depart="now", departPos=str(sim.lane.getLength("NC_0") - 60.0), departSpeed="max")
        sim.simulationStep()
        ego.step()
        lane = sim.vehicle.getLaneID("ego")
        stop = safety._inside_speed(ego.v, math.inf, lane)
        assert stop is not None and stop[1] == "sb" and stop[0] < 10.0, stop
        sim.vehicle.add("nl", "left", depart="now", departPos=str(sim.lane.getLength("SC_0") - 40.0), departSpeed="max")
        sim.simulationStep()
        ego.step()
        assert safety._inside_speed(ego.v, math.inf, sim.vehicle.getLaneID("ego")) is None


@pytest.mark.parametrize("car_back_m, yields", [(40.0, False), (120.0, True)])
def test_a_main_road_car_that_will_have_passed_before_the_ego_comes_into_its_way_is_not_waited_for(
        tmp_path, car_back_m, yields):
    """The same on a wide priority crossroads (radius 25 m): the ego crosses the main road
    from the minor one, and a car on the main road from the east (the far half of the junction,
    the ego's path 25 m on) is `car_back_m` before its line when the ego is 6 m before its own.
    SUMO's link makes it the ego's foe; from 40 m back it has passed before the ego could be in
    its way, and the ego does not stop for it; from 120 m back it yields."""
    network = wide_crossroads(tmp_path, 25.0, 1)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        assert "EC_0" in sim.lane.getFoes("SC_0", "CN_0")
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "SC", "CN", network=network, depart_pos=60.0)
        sim.route.add("main", ["EC", "CW"])
        gap, car_passed_first = _one_car_as_the_ego_comes(sim, ego, ("SC", "CN"), ("main", "EC_0", "CW"), car_back_m)
    _assert_passed_or_yielded(ego, log, gap, car_passed_first, yields)


def test_a_foe_link_that_keeps_clear_of_the_egos_body_is_not_waited_for(tmp_path):
    """A T junction of two-lane roads: the ego turns left from the minor road onto the main
    road's inner lane; a stream on the main road's outer lane goes straight on beside it, a car
    every 4 s. SUMO makes that lane the ego's foe (both links go onto the same road), but the
    stream's path keeps clear of the ego's body through the junction: the ego turns without
    waiting for the stream's end (at a spider ring's junction it had waited 73 s so, 1.4 times
    SUMO's driver's time), and the cars pass beside it."""
    network = _tee(tmp_path, lanes=2)
    log = tmp_path / "sumo.log"
    stream_until = 100.0
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        assert "e_in_0" in sim.lane.getFoes("s_in_1", "w_out_1")
        ego = sumo_crossroads.attach_ego(sim, "ego", "s_in", "w_out", network=network, depart_pos=200.0)
        sim.route.add("stream", ["e_in", "w_out"])
        k, gap, on_w_out = 0, math.inf, []
        while sim.simulation.getTime() < 200.0:
            t = sim.simulation.getTime()
            if t < stream_until and round(t * 20) % 80 == 0:
                sim.vehicle.add(f"c{k}", "stream", depart="now", departLane="0", departSpeed="max")
                sim.vehicle.setLaneChangeMode(f"c{k}", 0)
                k += 1
            sim.simulationStep()
            if not ego.step():
                break
            if not on_w_out and sim.vehicle.getRoadID("ego") == "w_out":
                on_w_out.append(t)
            for car in sim.vehicle.getIDList():
                if car != "ego" and sim.vehicle.getRoadID(car) in (":J_0", "w_out"):
                    gap = min(gap, body_gap_m(sim, "ego", car))
    text = log.read_text()
    assert ego.arrived and on_w_out and on_w_out[0] < stream_until - 20.0, on_w_out
    assert ego.stopped_s.get("yield", 0.0) == 0.0, ego.stopped_s
    assert "collision" not in text and "emergency braking" not in text, text
    assert gap > 0.5, gap


@pytest.mark.parametrize("stream, every_s, crosses_in_stream", [
    (("w_in", "e_out"), 9.0, True), (("w_in", "e_out"), 7.0, False), (("e_in", "w_out"), 10.0, False)])
def test_a_car_at_its_top_speed_that_only_crosses_the_egos_way_is_taken_as_far_as_it_can_drive(
        tmp_path, stream, every_s, crosses_in_stream):
    """The T junction: the ego turns left from the minor road while a main-road stream at its top
    speed (13.89 m/s, speed factor 1) passes, one car every `every_s` s. A car from the west only
    crosses the ego's turn: it is due while it can reach the ego's way before the ego's back has
    cleared it, no farther than it can drive at its top speed. The ego had taken it at 1.2 times
    its speed, as if it could speed up by a fifth, and waited for the end of a stream with 9 s
    gaps (SUMO's driver takes them, on game/bs3d: 1.31 and 1.36 of its time). A 7 s gap is still
    too short. A car from the east merges onto the ego's road and comes up behind it: there the
    fifth stays, and the ego lets a stream with 10 s gaps go."""
    network = _tee(tmp_path)
    log = tmp_path / "sumo.log"
    stream_until = 150.0
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)  # every car at the limit, its top speed
        ego = sumo_crossroads.attach_ego(sim, "ego", "s_in", "w_out", network=network, depart_pos=100.0)
        sim.route.add("stream", list(stream))
        on_w_out, gap = [], math.inf

        def watch(t):
            nonlocal gap
            if not on_w_out and sim.vehicle.getRoadID("ego") == "w_out":
                on_w_out.append(t)
            if sim.vehicle.getRoadID("ego") != "s_in":  # set off across the junction
                for car in sim.vehicle.getIDList():
                    if car != "ego":
                        gap = min(gap, body_gap_m(sim, "ego", car))

        drive_with_stream(sim, ego, "stream", every_s, stream_until, 300.0, watch)
    text = log.read_text()
    assert ego.arrived and on_w_out
    assert "collision" not in text and "emergency braking" not in text, text
    assert gap > 1.0, gap
    if crosses_in_stream:
        assert on_w_out[0] < stream_until - 60.0 and ego.stopped_s.get("yield", 0.0) > 0.0, (on_w_out, ego.stopped_s)
    else:
        assert on_w_out[0] > stream_until, on_w_out


@pytest.mark.parametrize("lateral_accel, crosses_between", [(2.0, True), (0.3, False)])
def test_the_egos_time_through_the_junction_is_no_sooner_than_its_speed_profile_allows(
        tmp_path, lateral_accel, crosses_between):
    """A priority crossroads (radius 8 m): the ego turns left from the minor road from the south
    across the minor road from the north, where two cars come straight on at 13.89 m/s, 14 s
    apart. Held to 2 m/s^2 of lateral acceleration the ego turns at about its set speed and
    takes the gap; held to 0.3 m/s^2 its speed profile takes it through the turn at 1-1.5 m/s,
    and the gap is too short for that: it waits for the second car. (It had reckoned its time at
    its accel up to its set speed, set off, and on game/bs3d, where the profile held it to
    1.3 m/s, stopped in a crossing car's way, which drove into it.)"""
    arms = {"W": (-150, 0), "E": (150, 0), "N": (0, 600), "S": (0, -150)}
    nodes = ('<nodes><node id="C" x="0" y="0" type="priority" radius="8"/>'
             + "".join(f'<node id="{n}" x="{x}" y="{y}"/>' for n, (x, y) in arms.items()) + "</nodes>")
    edges = "<edges>" + "".join(
        f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="1" speed="13.89" priority="{2 if n in "WE" else 1}"/>'
        for n in arms for a, b in ((n, "C"), ("C", n))) + "</edges>"
    network = plain_network(tmp_path, "crossroads", nodes, edges, "--no-turnarounds")
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "SC", "CW", network=network, depart_pos=100.0,
                                         lateral_accel=lateral_accel)
        sim.route.add("down", ["NC", "CS"])
        start = sim.lane.getLength("NC_0") - 222.0  # the first car comes as the ego reaches its line
        on_cw = second_in = None
        while sim.simulation.getTime() < 150.0:
            t = sim.simulation.getTime()
            for car, t_add in (("c0", 3.0), ("c1", 17.0)):
                if abs(t - t_add) < 1e-6:
                    sim.vehicle.add(car, "down", depart="now", departPos=str(start), departSpeed="max")
            sim.simulationStep()
            if not ego.step():
                break
            if on_cw is None and sim.vehicle.getRoadID("ego") == "CW":
                on_cw = t
            if second_in is None and "c1" in sim.vehicle.getIDList() and sim.vehicle.getRoadID("c1").startswith(":"):
                second_in = t
    text = log.read_text()
    assert ego.arrived and on_cw is not None and second_in is not None
    assert "collision" not in text and "emergency braking" not in text, text
    assert ego.stopped_s.get("yield", 0.0) > 0.0  # for the first car
    assert (on_cw < second_in) == crosses_between, (on_cw, second_in, ego.stopped_s)


@pytest.mark.parametrize("truck_front_m", [1.0, 5.0])
def test_a_car_whose_front_has_left_a_crossing_lane_while_its_back_is_in_the_egos_way_holds_it(
        tmp_path, truck_front_m):
    """A 25 m truck stands with its front on CE, `truck_front_m` into it, its back over the
    main road's eastbound internal lane (WC -> CE, 18.4 m) that the ego's straight link from
    the minor road (SC -> CN) crosses. SUMO counts the truck on CE only; the ego had looked at the
    vehicles on the crossing internal lanes alone and drove into a car leaving a junction with its
    back still in the ego's way (Ingolstadt, a multi-point turn's second piece). It waits before
    the line until the truck drives on, then crosses without touching it."""
    network = wide_crossroads(tmp_path, 6.0, 1)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "SC", "CN", 100.0)
        crossing = _via(sim, "WC_0", "CE_0")
        assert crossing in sim.lane.getInternalFoes(_via(sim, "SC_0", "CN_0"))
        sim.vehicletype.copy("DEFAULT_VEHTYPE", "truck")
        sim.vehicletype.setLength("truck", 25.0)
        sim.route.add("through", ["WC", "CE"])
        sim.vehicle.add("truck", "through", typeID="truck", depart="now", departPos="100", departSpeed="0")
        sim.simulationStep()
        sim.vehicle.moveTo("truck", "CE_0", truck_front_m)
        sim.vehicle.setSpeed("truck", 0.0)
        assert sim.lane.getLength(crossing) + truck_front_m < 25.0  # its back is over the whole crossing lane
        gaps, entered_before_release = [], False
        while sim.simulation.getTime() < 120.0 and not ego.arrived:
            t = sim.simulation.getTime()
            if t >= 60.0:
                if "truck" in sim.vehicle.getIDList():
                    sim.vehicle.setSpeed("truck", 10.0)
            elif sim.vehicle.getLaneID("ego")[:1] == ":":
                entered_before_release = True
            sim.simulationStep()
            ego.step()
            if "truck" in sim.vehicle.getIDList() and "ego" in sim.vehicle.getIDList():
                gaps.append(body_gap_m(sim, "ego", "truck"))
    assert not entered_before_release
    assert ego.arrived and min(gaps) > 0.0, min(gaps)



@pytest.mark.parametrize("car_back_m", [20.0, 40.0])
def test_a_foe_by_sumos_table_whose_lane_never_meets_the_egos_is_yielded_to_where_the_body_comes_near(
        tmp_path, car_back_m):
    """netgenerate's spider (4 arms, 3 circles), ring junction B1 (priority): the ego turns
    right from A1B1 onto B1B4 with priority, on a tight internal lane it turns wider than; a car
    from B2B1's left lane turns onto B1B4's left lane, `car_back_m` before its line as the ego is
    6 m before its own. SUMO's table makes the two links foes, but their lanes never meet (they
    end side by side), so SUMO makes neither yield; the ego's body swings out over the other's
    end. The ego waits for the car and keeps more than 1 m from it (it had driven on: bodies
    0.54 m into each other, or 0.4 m apart)."""
    net = build_spider(tmp_path, arms=4, circles=3)
    network = load_network(net)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(net), "--step-length", "0.05", "--log", str(log),
                                     "--no-step-log", "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        via, foe_via = _via(sim, "A1B1_0", "B1B4_0"), _via(sim, "B2B1_1", "B1B4_1")
        assert foe_via in sim.lane.getInternalFoes(via) and sim.lane.getFoes("A1B1_0", "B1B4_0") == ()
        sim.vehicletype.setSpeedDeviation("DEFAULT_VEHTYPE", 0.0)
        ego = sumo_crossroads.attach_ego(sim, "ego", "A1B1", "B1B4", network=network, depart_pos=20.0)
        sim.route.add("onto_left_lane", ["B2B1", "B1B4"])
        gap, car_passed_first = _one_car_as_the_ego_comes(sim, ego, ("A1B1", "B1B4"),
                                                          ("onto_left_lane", "B2B1_1", "B1B4"), car_back_m)
    _assert_passed_or_yielded(ego, log, gap, car_passed_first, True)


def _hold_car(sim, car: str, lane: str, along_m: float, off_m: float, turned_deg: float) -> None:
    """Hold vehicle `car` still (moveToXY every step) with its front bumper `along_m` along
    `lane`, `off_m` to the left of its centre line, its heading `turned_deg` clockwise from the
    lane's: as SUMO's sublane model shows a car that stopped part way through a lane change."""
    shape = np.asarray(sim.lane.getShape(lane), float)
    d = (shape[-1] - shape[0]) / np.linalg.norm(shape[-1] - shape[0])  # a straight lane
    x, y = shape[0] + along_m * d + off_m * np.array([-d[1], d[0]])
    angle = sim.lane.getAngle(lane, along_m) + turned_deg
    sim.vehicle.moveToXY(car, lane.rsplit("_", 1)[0], int(lane.rsplit("_", 1)[1]), float(x), float(y), angle, 2)
    sim.vehicle.setSpeed(car, 0.0)


@pytest.mark.parametrize(("where", "destination"), [("beside", "CE"), ("beside", "CN"), ("next road", "CE")])
def test_a_car_beside_turned_across_its_lane_with_its_back_over_the_egos_is_followed(tmp_path, where, destination):
    """A car on the lane beside the ego's stands turned 25 degrees across it, its front on its
    own lane's centre and its back 1.2 m into the ego's lane (SUMO's sublane model shows a car
    that stopped part way through a lane change at a lane's end so; its lateral offset, read at
    its front, keeps clear of the ego's lane). `beside`: on the ego's road, 60 m ahead; `next
    road`: 3 m into the road after the junction the ego drives straight through (getNeighbors
    looks beside the ego's own road only). Going on to CE the ego keeps to the right lane, to CN
    (a left turn) to the left one. On Fig. 1 the ego drove past such a car into its back,
    and out of a left turn up within SUMO's minGap of one. The ego stops behind it, keeps more
    than 0.5 m from its body until it is released, then arrives."""
    network = wide_crossroads(tmp_path, 6.0, 2)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "WC", destination, 20.0 if where == "beside" else 100.0)
        road = "WC" if where == "beside" else "CE"
        ego_lane = next(lane for lane in ego.safety.lane_track.lane_ids if lane.startswith(road + "_"))
        index = int(ego_lane[-1])
        assert index == (1 if destination == "CN" else 0)
        car_lane, side = f"{road}_{1 - index}", 1 if index == 1 else -1  # the ego's lane is to `side`
        sim.route.add("ahead", [road])
        sim.vehicle.add("car", "ahead", depart="now", departLane=car_lane[-1], departPos="30", departSpeed="0")
        sim.simulationStep()
        along = 80.0 if where == "beside" else 3.0
        turned = side * 25.0  # clockwise turns its back to the left: towards the ego's lane
        _hold_car(sim, "car", car_lane, along, 0.0, turned)
        sim.simulationStep()
        # the set-up: by its front the car keeps clear of the ego's width, by its back it reaches into it
        spacing = 0.5 * (sim.lane.getWidth(ego_lane) + sim.lane.getWidth(car_lane))  # between the lanes' centres
        into = 5.0 * math.sin(math.radians(25.0)) + 0.9 * math.cos(math.radians(25.0))  # its back's near corner
        assert spacing - 0.9 - 0.9 > 0.2 and spacing - into < 0.9, (spacing, into)
        gaps, held_until = [], 40.0
        while sim.simulation.getTime() < 150.0 and not ego.arrived:
            t = sim.simulation.getTime()
            if t < held_until:
                _hold_car(sim, "car", car_lane, along, 0.0, turned)
            elif t < held_until + 0.01:
                sim.vehicle.setSpeed("car", -1.0)  # released: SUMO drives it on
            sim.simulationStep()
            ego.step()
            if sim.simulation.getTime() < held_until and "ego" in sim.vehicle.getIDList():
                gaps.append(body_gap_m(sim, "ego", "car"))
    assert min(gaps) > 0.5, min(gaps)
    assert ego.stopped_s.get("leader", 0.0) > 5.0 and ego.arrived, (ego.stopped_s, ego.arrived)


def test_at_a_junction_no_one_arbitrates_a_follower_leaving_the_egos_lane_by_another_link_waits_behind_it(tmp_path):
    """netgenerate's spider (6 arms, 3 circles), its unregulated centre A1: the ego goes straight
    on from B1A1 onto A1B4; a car comes up behind it on its lane, at its top speed, and turns
    off onto A1B3. SUMO's driver sees the ego only while its back is on their lane: then it went
    on at 7-8 m/s along its internal lane, beside the ego's way, into the ego's body (0.43 m).
    SUMO is shown the ego standing at the line until its body has left that car's way, the car
    waits there, and the bodies keep more than 1 m apart."""
    net = build_spider(tmp_path, arms=6, circles=3)
    network = load_network(net)
    log = tmp_path / "sumo.log"
    with sumo_crossroads.simulation(["-n", str(net), "--step-length", "0.05", "--log", str(log), "--no-step-log",
                                     "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = _departed_ego(sim, network, "B1A1", "A1B4", 20.0)
        lane = sim.vehicle.getLaneID("ego")
        to_lane, via = next(link[0::4] for link in sim.lane.getLinks(lane) if link[0].startswith("A1B4_"))
        assert not sim.lane.getFoes(lane, to_lane) and not sim.lane.getInternalFoes(via)  # SUMO arbitrates nothing
        sim.route.add("turning_off", ["B1A1", "A1B3"])
        added, gaps, waited = False, [], False
        while sim.simulation.getTime() < 120.0 and not ego.arrived:
            if not added and sim.vehicle.getLanePosition("ego") > sim.lane.getLength(lane) - 25.0:
                sim.vehicle.add("car", "turning_off", depart="now", departLane=lane[-1], departPos="0", departSpeed="max")
                added = True
            sim.simulationStep()
            ego.step()
            ids = sim.vehicle.getIDList()
            if "car" in ids and "ego" in ids:
                gaps.append(body_gap_m(sim, "ego", "car"))
                waited |= sim.vehicle.getLaneID("car") == lane and sim.vehicle.getSpeed("car") < 0.1
    assert ego.arrived and not ego.body_contacts.contacts and "collision" not in log.read_text()
    assert waited and min(gaps) > 1.0, min(gaps)


def test_a_car_crossing_the_junction_ahead_is_no_leader_of_the_lane_beside(tmp_path):
    """SUMO's neighbour query names a car crossing the junction ahead (on an internal lane of
    another link) as a leader of the lane beside; in a lane change the ego took every leader
    there for its own, and on Fig. 1 it braked from 3 m/s to a stop within 0.35 s in the middle
    of its change for such a car, and the car following it on the target lane drove up within
    its minGap. A car on an internal lane the ego's track does not take is the junction checks'
    (`_crossing_ahead_of`); one on the ego's own internal lane or on a road is not."""
    network = wide_crossroads(tmp_path, 6.0, 1)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log"]) as sim:
        ego = _departed_ego(sim, network, "WC", "CE", 20.0)
        mine, crossing = _via(sim, "WC_0", "CE_0"), _via(sim, "SC_0", "CN_0")
        assert mine in ego.safety.lane_track.lane_ids and crossing not in ego.safety.lane_track.lane_ids
        sim.route.add("north", ["SC", "CN"])
        sim.vehicle.add("car", "north", depart="now", departPos="100", departSpeed="0")
        sim.simulationStep()
        seen = {}
        for lane, pos in ((crossing, 2.0), ("SC_0", 100.0), ("CN_0", 10.0)):
            sim.vehicle.moveTo("car", lane, pos)
            sim.simulationStep()
            seen[lane] = ego.safety._crossing_ahead_of("car")
        sim.route.add("east", ["WC", "CE"])
        sim.vehicle.add("ahead", "east", depart="now", departPos="140", departSpeed="0")
        sim.simulationStep()
        sim.vehicle.moveTo("ahead", mine, 2.0)
        sim.simulationStep()
        seen[mine] = ego.safety._crossing_ahead_of("ahead")
    assert seen == {crossing: True, "SC_0": False, "CN_0": False, mine: False}, seen

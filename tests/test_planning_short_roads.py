"""Short roads: lane changes that do not fit on their road move earlier. Onto the road before
where SUMO connects it to the lane needed; where it does not (it enters the short road only on
the wrong lane), the lane change is folded into the junction before the short road: the road
before's lane joins the short road's exit lane in that junction's turn, while SUMO's connection
(the lane plan) stays what SUMO has. Seen on game/A10KW: a one-lane road entering only lane 1 of
a 7.8 m two-lane road whose lane 0 alone turns right."""

from __future__ import annotations

import math

import numpy as np
import pytest

from netbuild import plain_network
from planning_properties import check_plan
from sumo_crossroads.planning import plan


def _short_road_net(tmp_path, bend_deg: float, length_m: float, into=(1,)):
    """A one-lane road AB (bending left by bend_deg at B) into a two-lane road BC of about
    length_m - 11 m whose lane 0 alone turns right onto CD and lane 1 alone goes on to CE; AB
    connects to BC's lanes `into`."""
    a = math.radians(bend_deg)
    nodes = (
        "<nodes>\n"
        f'  <node id="A" x="{-100 * math.cos(a):.2f}" y="{100 * math.sin(a):.2f}"/>\n'
        '  <node id="B" x="0" y="0" type="priority"/>\n'
        f'  <node id="C" x="{length_m}" y="0" type="priority"/>\n'
        f'  <node id="D" x="{length_m}" y="-100"/>\n'
        f'  <node id="E" x="{length_m + 100}" y="0"/>\n'
        "</nodes>\n")
    edges = (
        "<edges>\n"
        '  <edge id="AB" from="A" to="B" numLanes="1" speed="13.89"/>\n'
        '  <edge id="BC" from="B" to="C" numLanes="2" speed="13.89"/>\n'
        '  <edge id="CD" from="C" to="D" numLanes="1" speed="13.89"/>\n'
        '  <edge id="CE" from="C" to="E" numLanes="1" speed="13.89"/>\n'
        "</edges>\n")
    connections = (
        "<connections>\n"
        + "".join(f'  <connection from="AB" to="BC" fromLane="0" toLane="{k}"/>\n' for k in into) +
        '  <connection from="BC" to="CD" fromLane="0" toLane="0"/>\n'
        '  <connection from="BC" to="CE" fromLane="1" toLane="0"/>\n'
        "</connections>\n")
    return plain_network(tmp_path, "n", nodes, edges, "--offset.disable-normalization", "--no-turnarounds",
                         connections=connections)


@pytest.mark.parametrize("bend_deg", [0.0, 20.0])
def test_lane_change_folded_into_the_junction_before_a_short_road(tmp_path, bend_deg):
    network = _short_road_net(tmp_path, bend_deg, 17.0)
    short = network.edge("BC")
    assert short.getLength() < 8.0  # a lane change of 3.2 m needs 8.03 m at kappa_max 0.2, sharpness 0.3
    p = plan(network, "AB", "CD")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert p.route.roads == ("AB", "BC", "CD")
    # the lane plan stays SUMO's: AB enters BC on lane 1, which the ego leaves for lane 0
    b, c = p.lane_plan.junctions
    assert (b.from_lane, b.to_lane) == (0, 1) and (c.from_lane, c.to_lane) == (0, 0)
    assert (p.lane_plan.roads[1].entry_lane, p.lane_plan.roads[1].exit_lane) == (1, 0)
    # the lane change is in the junction's turn, reported for the ego's gap acceptance (to the right)
    through_b = [m for m in p.maneuvers if m.junction == "B"]
    assert through_b and through_b[-1].to_road == "BC" and through_b[-1].to_lane == 0
    assert not [m for m in p.maneuvers if m.kind == "lane_change"]
    (s0, s1, side), = p.lane_changes
    assert side == -1 and s0 == pytest.approx(through_b[0].s_start) and s1 == pytest.approx(through_b[-1].s_end)


def test_lane_change_moves_onto_the_road_before_where_sumo_connects_it(tmp_path):
    """Where the road before connects to the lane needed, the lane change is made there (a
    lane change proper, on the road before; SUMO's connection enters the short road on its
    exit lane)."""
    network = _short_road_net(tmp_path, 0.0, 17.0, into=(0, 1))
    p = plan(network, "AB", "CD")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert [(r.entry_lane, r.exit_lane) for r in p.lane_plan.roads] == [(0, 0), (0, 0), (0, 0)]
    assert not p.lane_changes


def _near_u_net(tmp_path, dy: float = 10.0):
    """One-way roads meeting at J: `in` from X (100, dy) bending at (6, 4) into J (0, 0), `out`
    from J to Y (100, -dy), `on` straight on to the west, `back` to V (100, 3 dy): SUMO's
    turnaround of `in` is `back`, so in -> out is a left turn of about 165 degrees ('l') between
    lanes 4.4 m apart (a 1.2 m crossover between their edges), as on game/A10KW."""
    nodes = (
        "<nodes>\n"
        f'  <node id="X" x="100" y="{dy}"/>\n  <node id="J" x="0" y="0" type="priority"/>\n'
        f'  <node id="Y" x="100" y="{-dy}"/>\n  <node id="Z" x="-100" y="0"/>\n  <node id="V" x="100" y="{3 * dy}"/>\n'
        "</nodes>\n")
    edges = (
        "<edges>\n"
        f'  <edge id="in" from="X" to="J" numLanes="1" speed="13.89" shape="100,{dy} 6,4 0,0"/>\n'
        '  <edge id="out" from="J" to="Y" numLanes="1" speed="13.89"/>\n'
        '  <edge id="on" from="J" to="Z" numLanes="1" speed="13.89"/>\n'
        '  <edge id="back" from="J" to="V" numLanes="1" speed="13.89"/>\n'
        "</edges>\n")
    return plain_network(tmp_path, "u", nodes, edges, "--offset.disable-normalization")


@pytest.mark.parametrize("dy", [10.0, 12.0])
def test_a_near_u_turn_is_turned_around(tmp_path, dy):
    """A left turn too sharp for a corner turn or the internal lane within kappa_max (the lanes
    are far closer than a U-turn needs) is turned around like a turnaround across a median: a
    three-point turn on the lanes and in the junction."""
    network = _near_u_net(tmp_path, dy)
    (c,) = network.edge("in").getOutgoing()[network.edge("out")]
    assert c.getDirection() == "l"
    p = plan(network, "in", "out")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert p.route.roads == ("in", "out")
    (m,) = [m for m in p.maneuvers if m.junction == "J"]
    assert m.kind == "multi_point_turn" and m.from_road == "in" and m.to_road == "out"
    assert not p.lane_changes


def _bend_net(tmp_path, deflection_deg: float):
    """Two-way one-lane roads A-J and J-B meeting at J with a right turn of deflection_deg from
    AJ onto JB (SUMO's junction is small: the corner turn at kappa_max cuts across its inside)."""
    h = math.radians(90.0 - deflection_deg)
    nodes = (
        '<nodes>\n  <node id="A" x="0" y="-100"/>\n  <node id="J" x="0" y="0" type="priority"/>\n'
        f'  <node id="B" x="{100 * math.cos(h):.2f}" y="{100 * math.sin(h):.2f}"/>\n</nodes>\n')
    edges = (
        "<edges>\n" + "".join(f'  <edge id="{a}{b}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>\n'
                              for a, b in ("AJ", "JA", "JB", "BJ")) + "</edges>\n")
    return plain_network(tmp_path, "b", nodes, edges, "--offset.disable-normalization")


@pytest.mark.parametrize("deflection_deg", [95.0, 105.0])
def test_a_right_turn_on_one_lane_roads_is_taken_to_the_outside_of_its_lane(tmp_path, deflection_deg):
    """On one-lane roads (no wide turn: SUMO connects lane 0 only) a sharp right turn at
    kappa_max leaves the lanes on the inside of the turn; taken up to 1 m to the outside (left)
    within the lane, with a lane shift before and after it, it stays on the lanes. The ego's
    centre stays on its lane (SUMO keeps mapping it there), and a lane shift is no lane change."""
    import numpy as np

    from planning_properties import distance_to_polyline

    network = _bend_net(tmp_path, deflection_deg)
    p = plan(network, "AJ", "JB")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert p.route.roads == ("AJ", "JB")
    assert [m.road for m in p.maneuvers if m.kind == "lane_shift"] == ["AJ", "JB"]
    assert not p.lane_changes
    s, x, y, _, _ = p.path.sample(0.1)
    for m in p.maneuvers:
        if m.road is not None:
            sel = (s >= m.s_start) & (s <= m.s_end)
            lane = np.asarray(network.edge(m.road).getLane(0).getShape(), float)[:, :2]
            assert distance_to_polyline(np.c_[x[sel], y[sel]], lane)[0].max() <= 1.0 + 1e-6


def test_a_destination_lane_ending_in_a_short_bent_stub(tmp_path):
    """A destination lane whose last segment (1.2 m, bent 25 degrees: as OSM roads often end in
    SUMO) is too short for the bend before it: the path ends at the bend, on the lane (as a
    departure lane's first stub is dropped), instead of refusing the road as too short."""
    nodes = (
        '<nodes>\n  <node id="A" x="-100" y="0"/>\n  <node id="B" x="0" y="0" type="priority"/>\n'
        '  <node id="C" x="100.75" y="0.35"/>\n  <node id="D" x="0" y="-100"/>\n</nodes>\n')
    edges = (
        "<edges>\n"
        '  <edge id="AB" from="A" to="B" numLanes="1" speed="13.89"/>\n'
        '  <edge id="DB" from="D" to="B" numLanes="1" speed="13.89"/>\n'
        '  <edge id="BC" from="B" to="C" numLanes="1" speed="13.89" shape="0,0 100,0 100.75,0.35"/>\n'
        "</edges>\n")
    network = plain_network(tmp_path, "s", nodes, edges, "--no-turnarounds", "--offset.disable-normalization")
    shape = network.edge("BC").getLane(0).getShape()
    assert math.dist(shape[-1][:2], shape[-2][:2]) < 1.3
    p = plan(network, "AB", "BC")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    end = p.path.end_pose
    assert math.dist((end.x, end.y), shape[-2][:2]) < 0.05  # at the bend


def test_a_destination_road_a_little_shorter_than_its_last_turn_needs_is_driven_to_its_end():
    """game/bs3d's 7745716#4 is 0.2 m long, 0.09 m shorter than the turn into it needs at the
    least: the path ends that far past the road's end (where SUMO's arrival is), within
    END_SLACK_M, instead of a refusal. A destination road 8 m too short still refuses."""
    from sumo_crossroads.network import load_network, sumo_example_networks
    from sumo_crossroads.planning.legs import END_SLACK_M
    from sumo_crossroads.errors import PlanningError

    network = load_network(sumo_example_networks() / "bs3d" / "bs.net.xml")
    p = plan(network, "33049438#1", "7745716#4")
    check_plan(network, p, heading_tol=1e-3, on_lane_tol=END_SLACK_M)
    lane = network.edge("7745716#4").getLane(0).getShape()
    end = p.path.end_pose
    past = math.dist((end.x, end.y), lane[-1][:2])
    assert 0.0 < past <= END_SLACK_M
    a10kw = load_network(sumo_example_networks() / "A10KW" / "osm.net.xml")
    with pytest.raises(PlanningError, match="road 5067107#1"):
        plan(a10kw, "164719879", "5067107#1")


def test_a_departure_road_a_little_shorter_than_its_first_turn_needs_is_departed_from_its_start():
    """game/bs3d's 38167738#6 is 0.2 m long, 0.04 m shorter than the turn out of it needs at the
    least: departing from its start, the path starts that far before it, within END_SLACK_M (the
    front bumper, ahead of the path's point, is on the road), instead of a refusal. A departure
    asked for further along leaves no such room: still refused. DRT's 46424277, 3.5 m too short,
    still refuses."""
    from sumo_crossroads.network import load_network, sumo_example_networks
    from sumo_crossroads.planning.legs import END_SLACK_M
    from sumo_crossroads.errors import PlanningError

    network = load_network(sumo_example_networks() / "bs3d" / "bs.net.xml")
    p = plan(network, "38167738#6", "38167738#4")
    check_plan(network, p, heading_tol=1e-3, on_lane_tol=END_SLACK_M)
    lane = network.edge("38167738#6").getLane(p.lane_plan.roads[0].entry_lane).getShape()
    start = p.path.evaluate(np.array([0.0]))
    before = math.dist((float(start[0][0]), float(start[1][0])), lane[0][:2])
    assert 0.0 < before <= END_SLACK_M
    assert p.depart_pos == 0.0
    with pytest.raises(PlanningError, match="road 38167738#6"):
        plan(network, "38167738#6", "38167738#4", depart_pos=0.1)
    drt = load_network(sumo_example_networks() / "DRT" / "osm.net.xml")
    with pytest.raises(PlanningError, match="road 46424277"):
        plan(drt, "46424277", "142575710#5")

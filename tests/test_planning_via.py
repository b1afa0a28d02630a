"""The via repair: at a junction named in `via` the legs follow the connection's internal lane
(SUMO's via lane) instead of meeting at one corner; the path keeps every property and runs
along that internal lane through the junction."""

from __future__ import annotations

import numpy as np
import pytest

from planning_properties import LANE_TOL_M, check_plan, distance_to_polyline
from sumo_crossroads.network import build_spider, load_network
from sumo_crossroads.planning import PlannerParams, plan, plan_route
from sumo_crossroads.planning.legs import via_shape


@pytest.fixture(scope="module")
def spider(tmp_path_factory):
    return load_network(build_spider(tmp_path_factory.mktemp("spider"), 7, 2))


@pytest.mark.parametrize("origin, destination", [("B7C7", "B1B2"), ("B6C6", "C2C3"), ("B3A1", "C1C7")])
def test_turn_along_the_internal_lane(spider, origin, destination):
    corner = plan(spider, origin, destination, PlannerParams(max_via_deviation_m=1e9))  # corners only
    j = next(j for j in corner.lane_plan.junctions if j.direction in "lr")
    p = plan_route(spider, corner.route, via={j.junction})
    check_plan(spider, p, heading_tol=0.05, on_lane_tol=0.05)
    lane_in = np.asarray(spider.edge(j.from_road).getLane(j.from_lane).getShape())[:, :2]
    lane_out = np.asarray(spider.edge(j.to_road).getLane(j.to_lane).getShape())[:, :2]
    shape = np.vstack([lane_in, via_shape(spider, j), lane_out])  # incoming lane, internal lane, outgoing lane
    width = spider.edge(j.to_road).getLane(j.to_lane).getWidth()
    inner = [m for m in p.maneuvers if m.junction == j.junction]
    assert inner
    s = np.linspace(inner[0].s_start, inner[-1].s_end, 200)
    x, y, _, _ = p.path.evaluate(s)
    along_via, _ = distance_to_polyline(np.c_[x, y], shape)
    assert np.max(along_via) <= 0.5 * width + LANE_TOL_M  # within the lanes and the internal lane
    if j.direction == "l":  # SUMO's internal lane of a left turn bends at several vertices: several turns
        assert len(inner) > len([m for m in corner.maneuvers if m.junction == j.junction])


def _sumo_internal_chain(net_file, from_lane: str, to_lane: str) -> list[str]:
    """The internal lanes SUMO itself drives from from_lane to to_lane (libsumo's link chain)."""
    import libsumo

    libsumo.start(["sumo", "-n", str(net_file), "--no-step-log", "true"])
    try:
        link = next(k for k in libsumo.lane.getLinks(from_lane) if k[0] == to_lane)
        chain, via = [], link[4]
        while via:
            chain.append((via, libsumo.lane.getShape(via)))
            via = next((k[4] for k in libsumo.lane.getLinks(via) if k[4]), "")
    finally:
        libsumo.close()
    return chain


def test_a_left_turn_with_a_waiting_point_follows_all_its_internal_lanes(tmp_path):
    """On two-lane roads with oncoming traffic SUMO splits a left turn at its internal waiting
    point into two internal lanes; the first one's connection names the second as its via. The
    shape followed is both lanes (it was the first and a chord to the road, 2.2 m inside the
    turn: the ego cut across the oncoming left turners' waiting place)."""
    from sumo_crossroads.network import build_netgenerate_grid

    net_file = build_netgenerate_grid(tmp_path, number=3, length_m=100.0, lanes=2)
    network = load_network(net_file)
    corner = plan(network, "A2A1", "B1C1", PlannerParams(max_via_deviation_m=1e9))
    j = next(j for j in corner.lane_plan.junctions if j.direction == "l")
    chain = _sumo_internal_chain(net_file, f"{j.from_road}_{j.from_lane}", f"{j.to_road}_{j.to_lane}")
    assert len(chain) == 2  # the waiting point splits it
    sumo_points = np.array([p for _id, shape in chain for p in shape])
    shape = via_shape(network, j)
    assert distance_to_polyline(sumo_points, shape)[0].max() <= 0.02  # every internal lane's point is on it
    p = plan(network, "A2A1", "B1C1")  # the via repair: it follows the whole internal lane
    inner = [m for m in p.maneuvers if m.junction == j.junction]
    x, y, _, _ = p.path.evaluate(np.linspace(inner[0].s_start, inner[-1].s_end, 200))
    lane_in = np.asarray(network.edge(j.from_road).getLane(j.from_lane).getShape())[:, :2]
    lane_out = np.asarray(network.edge(j.to_road).getLane(j.to_lane).getShape())[:, :2]
    width = network.edge(j.to_road).getLane(j.to_lane).getWidth()
    along, _ = distance_to_polyline(np.c_[x, y], np.vstack([lane_in, sumo_points, lane_out]))
    assert along.max() <= 0.25 * width
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)


def test_a_junction_whose_internal_lane_cannot_be_followed_leaves_the_others_to_follow_theirs():
    """game/A10KW, 26216780#1 -> 256366928#0: five junctions of the corner plan leave their
    internal lanes by more than max_via_deviation_m; following one of them fails (its connector is
    too short for its turns), and that had kept all five on the corner plan, one of them 2.8 m
    from its internal lane (SUMO lost the ego's lane position there and its follower drove into
    it). The failing junction keeps its corner turn; the others follow their internal lanes."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.planning.via_check import deviation_from_internal_lane

    network = load_network(sumo_example_networks() / "A10KW" / "osm.net.xml")
    p = plan(network, "26216780#1", "256366928#0")
    left = "cluster_1643085231_21432440_32500280_32500282"
    devs = {m.junction: deviation_from_internal_lane(network, p.path, m) for m in p.maneuvers
            if m.junction and m.kind in ("turn", "s_curve")}
    assert devs[left] <= p.params.max_via_deviation_m, devs[left]
    corner = plan(network, "26216780#1", "256366928#0", PlannerParams(max_via_deviation_m=1e9))
    before = {m.junction: deviation_from_internal_lane(network, corner.path, m) for m in corner.maneuvers
              if m.junction == left}
    assert before[left] > 2.0  # the corner turn there is far from its lane
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)

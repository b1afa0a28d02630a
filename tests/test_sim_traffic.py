"""Background traffic from randomTrips + duarouter, and the ego among it without collisions."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import sumolib
from test_sim_nets import lane_path

from sumo_crossroads.network import fig1_net_path, load_network, shortest_route
from sumo_crossroads.sim.ego import EgoVehicle, PathFollower
from sumo_crossroads.sim.sumo import COLLISION_FILE, close_sumo, start_sumo, sumo_command
from sumo_crossroads.sim.traffic import BACKGROUND_FILE, background_traffic, read_background


def test_background_is_seeded_spread_and_routable(tmp_path):
    net_file = fig1_net_path()
    net = sumolib.net.readNet(str(net_file))
    a, b, c = (tmp_path / d for d in "abc")
    for d in (a, b, c):
        d.mkdir()
    fa = background_traffic(net_file, a, 60, seed=3, duration_s=60.0)
    fb = background_traffic(net_file, b, 60, seed=3, duration_s=60.0)
    fc = background_traffic(net_file, c, 60, seed=4, duration_s=60.0)
    assert fa == a / BACKGROUND_FILE and sorted(p.name for p in a.iterdir()) == [BACKGROUND_FILE]
    va, vb, vc = read_background(fa), read_background(fb), read_background(fc)
    assert va == vb and va != vc
    assert 54 <= len(va) <= 60
    departs = np.array([d for _, d, _ in va])
    assert departs.min() >= 0.0 and departs.max() < 60.0 and np.all(np.diff(departs) > 0)
    for _, _, edges in va:
        assert len(edges) >= 2
        for e1, e2 in zip(edges, edges[1:]):
            assert net.getEdge(e2) in net.getEdge(e1).getOutgoing()


def test_bad_traffic_requests(tmp_path):
    with pytest.raises(ValueError):
        background_traffic(fig1_net_path(), tmp_path, -1)
    with pytest.raises(ValueError):
        background_traffic(fig1_net_path(), tmp_path, 10, duration_s=0.0)
    assert read_background(background_traffic(fig1_net_path(), tmp_path, 0)) == []


@pytest.mark.parametrize("seed", [1, 2])
def test_ego_crosses_fig1_among_traffic_without_collisions(tmp_path, seed):
    net_file = fig1_net_path()
    route = shortest_route(load_network(net_file), "r11", "r15").roads
    routes = background_traffic(net_file, tmp_path, 80, seed=seed, duration_s=80.0)
    sim = start_sumo(sumo_command(net_file, tmp_path, seed=seed, routes=[routes], fcd="none"))
    try:
        path = lane_path(net_file, route, start_m=5.0, end_m=50.0)
        assert path.lane_changes  # r11 -> r15 changes lanes before its left turn
        ego = EgoVehicle(sim, "ego", route, PathFollower(path, path.lane_changes))
        steps = departed = 0
        while ego.step() and steps < 8000:
            sim.simulationStep()
            steps += 1
            departed += sim.simulation.getDepartedNumber()
        assert ego.arrived
        assert departed >= 60  # the ego's trip overlapped the whole traffic wave
    finally:
        close_sumo(sim)
    hits = [c.attrib for c in ET.parse(tmp_path / COLLISION_FILE).getroot().iter("collision")]
    assert [h for h in hits if "ego" in (h.get("collider"), h.get("victim"))] == []

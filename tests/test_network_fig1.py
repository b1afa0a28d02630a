"""The bundled Fig. 1 reconstruction, read back with sumolib, against every constraint of the map."""

from __future__ import annotations

import math
import re
from pathlib import Path

import networkx as nx
import pytest
import sumolib

from sumo_crossroads.cli import main
from sumo_crossroads.network import PAPER_ROUTES, fig1_net_path, load_network, shortest_route
from sumo_crossroads.network import fig1 as fig1_module
from sumo_crossroads.network.build import netconvert_version

FIG1_DIR = Path(__file__).resolve().parents[1] / "networks" / "fig1"
LANE_WIDTH = 3.0
ROAD_LENGTH = 100.0


@pytest.fixture(scope="module")
def network():
    return load_network(fig1_net_path())


@pytest.fixture(scope="module")
def edges(network):
    return {e.getID(): e for e in network.net.getEdges(withInternal=False)}


def test_bundled_file_is_the_checkout_one():
    assert fig1_net_path() == FIG1_DIR / "fig1.net.xml"


def test_roads_are_r1_to_rN_contiguous(edges):
    numbers = sorted(int(re.fullmatch(r"r(\d+)", e).group(1)) for e in edges)
    assert numbers[0] == 1 and numbers == list(range(1, len(numbers) + 1))
    assert len(numbers) >= 22


def test_every_road_is_one_way(edges):
    ends = {(e.getFromNode().getID(), e.getToNode().getID()) for e in edges.values()}
    assert all((b, a) not in ends for a, b in ends)


def test_lane_counts_and_widths(edges):
    for name, e in edges.items():
        assert len(e.getLanes()) == (1 if name == "r22" else 2), name
        assert all(lane.getWidth() == pytest.approx(LANE_WIDTH) for lane in e.getLanes()), name


def test_road_lengths_centre_to_centre(edges, network):
    for name, e in edges.items():
        a, b = e.getFromNode().getCoord(), e.getToNode().getCoord()
        assert math.dist(a, b) == pytest.approx(ROAD_LENGTH), name
        assert network.roads[name].length == pytest.approx(ROAD_LENGTH), name


def _heading(p, q):
    return math.atan2(q[1] - p[1], q[0] - p[0])


def _roads_in(node):
    return [e for e in node.getIncoming() if e.getFunction() == ""]


def _roads_out(node):
    return [e for e in node.getOutgoing() if e.getFunction() == ""]


def test_directions_are_axis_aligned_and_lanes_centred(edges, network):
    allowed = (0.0, math.pi / 2, math.pi, -math.pi / 2)
    for name, e in edges.items():
        direction = network.roads[name].direction
        assert any(abs(math.remainder(direction - d, 2 * math.pi)) < 1e-9 for d in allowed), name
        a = e.getFromNode().getCoord()
        normal_left = (-math.sin(direction), math.cos(direction))
        n = len(e.getLanes())
        for lane in e.getLanes():
            shape = lane.getShape()
            for p, q in zip(shape, shape[1:]):
                assert abs(math.remainder(_heading(p, q) - direction, 2 * math.pi)) < 1e-6, lane.getID()
            # spreadType center: lane k at (k - (n - 1) / 2) lane widths left of the node line
            offset = (shape[0][0] - a[0]) * normal_left[0] + (shape[0][1] - a[1]) * normal_left[1]
            assert offset == pytest.approx((lane.getIndex() - (n - 1) / 2) * LANE_WIDTH, abs=1e-6)


def test_four_way_crossroads_with_traffic_lights(network, edges):
    for node in network.net.getNodes():
        incoming, outgoing = _roads_in(node), _roads_out(node)
        if len(incoming) + len(outgoing) == 1:
            assert node.getType() == "dead_end"
            continue
        assert (len(incoming), len(outgoing)) == (2, 2), node.getID()
        assert node.getType() == "traffic_light", node.getID()
        headings = {round(math.degrees(network.roads[e.getID()].direction)) % 360 for e in incoming + outgoing}
        assert len(headings) == 2  # two crossing one-way streets
    programs = re.findall(r'<tlLogic id="[^"]+" type="(\w+)"', network.path.read_text())
    assert programs == ["actuated"] * 16


def test_lane_connections_follow_the_turn_rule(edges):
    for name, e in edges.items():
        n_in = len(e.getLanes())
        for to_edge, conns in e.getOutgoing().items():
            n_out = len(to_edge.getLanes())
            pairs = sorted((c.getFromLane().getIndex(), c.getToLane().getIndex()) for c in conns)
            directions = {c.getDirection() for c in conns}
            assert len(directions) == 1, (name, to_edge.getID())
            direction = directions.pop()
            assert direction in "slr", (name, to_edge.getID())  # no U-turns
            if direction == "r":
                assert pairs == [(0, 0)]
            elif direction == "l":
                assert pairs == [(n_in - 1, n_out - 1)]
            elif n_in == n_out:
                assert pairs == [(i, i) for i in range(n_in)]
            else:  # r22, one lane, into a two-lane road: fans out
                assert n_in == 1 and pairs == [(0, k) for k in range(n_out)]


def test_every_movement_at_a_crossroads_is_possible(edges):
    for name, e in edges.items():
        ahead = e.getToNode()
        if not _roads_out(ahead):
            continue
        reachable = {to.getID() for to in e.getOutgoing()}
        assert reachable == {o.getID() for o in _roads_out(ahead)}, name


def _lane_changes(turns):
    sides = [t for t in turns if t in "lr"]
    return sum(a != b for a, b in zip(sides, sides[1:]))


def test_paper_routes_exist_with_left_right_turns_and_lane_changes(network):
    routes = [shortest_route(network, a, b) for a, b in PAPER_ROUTES]
    all_turns = [t for r in routes for t in r.turns]
    assert "l" in all_turns and "r" in all_turns
    assert sum(_lane_changes(r.turns) for r in routes) >= 1
    for (a, b), r in zip(PAPER_ROUTES, routes):
        assert (r.roads[0], r.roads[-1]) == (a, b)
        assert len(list(nx.all_shortest_paths(network.graph, a, b, weight="weight"))) == 1  # no tie
        assert r.cost == pytest.approx(sum(network.roads[x].length for x in r.roads[:-1]))
        for x, y, t in zip(r.roads, r.roads[1:], r.turns):
            assert network.graph[x][y]["direction"] == t
    tracked = routes[-1]
    driven = sum(network.roads[x].length for x in tracked.roads)
    assert 400 <= driven <= 500  # r11 -> r15, Figs. 11-14


def test_regeneration_is_byte_identical(tmp_path, capsys):
    assert main(["network", "fig1", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "fig1.net.xml")
    names = ["fig1.nod.xml", "fig1.edg.xml", "fig1.con.xml", "fig1.netccfg"]
    for name in names:
        assert (tmp_path / name).read_bytes() == (FIG1_DIR / name).read_bytes(), name
    bundled = (FIG1_DIR / "fig1.net.xml").read_bytes()
    if f"netconvert {netconvert_version()} ".encode() not in bundled[:300]:
        pytest.skip(f"bundled net was built by another netconvert than {netconvert_version()}")
    assert (tmp_path / "fig1.net.xml").read_bytes() == bundled
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*names, "fig1.net.xml"])


def test_fig1_net_path_builds_into_cache_without_checkout(tmp_path, monkeypatch):
    monkeypatch.setattr(fig1_module, "_checkout_net", lambda: tmp_path / "absent" / "fig1.net.xml")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    path = fig1_net_path()
    assert path.is_relative_to(tmp_path / "cache" / "sumo-crossroads")
    assert path.is_file() and fig1_net_path() == path
    assert set(load_network(path).roads) == set(load_network(FIG1_DIR / "fig1.net.xml").roads)
    assert sumolib.net.readNet(str(path)).getEdge("r22").getLaneNumber() == 1

"""Grids, lane naming, the road digraph, Dijkstra and the network stage's errors."""

from __future__ import annotations

import json
import math
import random
import re

import networkx as nx
import pytest
import sumolib

from sumo_crossroads.cli import main
from sumo_crossroads.errors import NetworkError, NoRouteError, UnknownRoadError
from sumo_crossroads.network import (
    NetworkSpec,
    Road,
    build_grid,
    build_network,
    fig1_net_path,
    load_network,
    shortest_route,
)
from sumo_crossroads.network.build import NodeSpec, RoadSpec


@pytest.fixture(scope="module")
def grid_path(tmp_path_factory):
    return build_grid(tmp_path_factory.mktemp("grid"), 5, 6)


@pytest.fixture(scope="module")
def grid(grid_path):
    return load_network(grid_path)


@pytest.fixture(scope="module")
def fig1():
    return load_network(fig1_net_path())


def _routable_pairs(network, count, seed):
    # roads next to a grid corner are reachable only from the fringe: draw from the largest
    # strongly connected set of roads, where every pair has a route
    roads = sorted(max(nx.strongly_connected_components(network.graph), key=len))
    rng = random.Random(seed)
    return [tuple(rng.sample(roads, 2)) for _ in range(count)]


# --- grids ---


def test_grid_has_rows_cols_crossroads_and_contiguous_names(grid):
    rows, cols = 5, 6
    assert len(grid.roads) == rows * (cols + 1) + cols * (rows + 1)
    assert sorted(int(n[1:]) for n in grid.roads) == list(range(1, len(grid.roads) + 1))
    crossroads = [n for n in grid.net.getNodes() if n.getType() == "traffic_light"]
    assert len(crossroads) == rows * cols
    for road in grid.roads.values():
        assert road.num_lanes == 2 and road.length == pytest.approx(100.0)


def test_grid_cli_options(tmp_path, capsys):
    args = ["network", "grid", "--rows", "2", "--cols", "3", "--length", "80", "--lanes", "3"]
    assert main([*args, "--lane-width", "3.5", "--junction-type", "priority", "--out", str(tmp_path)]) == 0
    net_path = capsys.readouterr().out.strip()
    net = sumolib.net.readNet(net_path)
    assert {e.getLaneNumber() for e in net.getEdges()} == {3}
    assert {lane.getWidth() for e in net.getEdges() for lane in e.getLanes()} == {3.5}
    junctions = [n for n in net.getNodes() if n.getType() != "dead_end"]
    assert len(junctions) == 6 and {n.getType() for n in junctions} == {"priority"}
    roads = load_network(net_path).roads
    assert {round(r.length, 6) for r in roads.values()} == {80.0}


@pytest.mark.slow
def test_60x60_grid_builds(tmp_path):
    path = build_grid(tmp_path, 60, 60)
    network = load_network(path)
    assert len(network.roads) == 2 * 60 * 61
    origin, destination = _routable_pairs(network, 1, seed=3)[0]
    assert shortest_route(network, origin, destination).roads[-1] == destination


# --- roads and lanes ---


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_paper_j_and_sumo_index_are_inverse(n):
    road = Road("r7", "r7", n, 100.0, 90.0, 0.0)
    js = road.paper_lanes()
    assert sorted(road.sumo_index(j) for j in js) == list(range(n))
    assert all(road.paper_j(road.sumo_index(j)) == j for j in js)
    leftmost = js[0]
    assert road.sumo_index(leftmost) == n - 1  # j = 1 (or 0) is the leftmost lane
    with pytest.raises(ValueError):
        road.sumo_index(n + 1)
    with pytest.raises(ValueError):
        road.paper_j(n)


def test_lane_names_of_fig1(fig1):
    r1, r22 = fig1.road("r1"), fig1.road("r22")
    assert r1.lane_label(1) == "lambda_1-1" and r1.lane_id(1) == "r1_1" and r1.lane_id(2) == "r1_0"
    assert r22.paper_lanes() == (0,) and r22.lane_id(0) == "r22_0" and r22.lane_label(0) == "lambda_22-0"
    with pytest.raises(ValueError):
        r22.sumo_index(1)


def test_j_1_is_geometrically_leftmost(fig1):
    for road in fig1.roads.values():
        if road.num_lanes < 2:
            continue
        left = (-math.sin(road.direction), math.cos(road.direction))
        lanes = [fig1.net.getLane(road.lane_id(j)) for j in road.paper_lanes()]
        offsets = [sum(a * b for a, b in zip(lane.getShape()[0], left)) for lane in lanes]
        assert offsets == sorted(offsets, reverse=True), road.name  # j increases to the right


def test_roads_of_a_network_not_named_r_i(tmp_path):
    nodes = (NodeSpec("w", -100, 0, False), NodeSpec("c", 0, 0, True), NodeSpec("e", 100, 0, False),
             NodeSpec("s", 0, -100, False), NodeSpec("n", 0, 100, False))
    roads = (RoadSpec("west_in", "w", "c", 2), RoadSpec("east_out", "c", "e", 2),
             RoadSpec("south_in", "s", "c", 1), RoadSpec("north_out", "c", "n", 2))
    path = build_network(NetworkSpec("mine", nodes, roads, junction_type="priority"), tmp_path)
    network = load_network(path)
    assert set(network.roads) == {"west_in", "east_out", "south_in", "north_out"}
    assert network.road("west_in").number is None
    assert network.road("west_in").lane_label(1) == "lambda_west_in-1"
    route = shortest_route(network, "south_in", "east_out")
    assert route.roads == ("south_in", "east_out") and route.turns == ("r",)
    assert shortest_route(network, "west_in", "north_out").turns == ("l",)


# --- digraph and Dijkstra ---


def test_graph_arcs_are_the_lane_connections(grid):
    for name, road in grid.roads.items():
        edge = grid.net.getEdge(road.edge_id)
        successors = {e.getID() for e, conns in edge.getOutgoing().items() if conns}
        assert set(grid.graph.successors(name)) == successors
        for b in successors:
            arc = grid.graph[name][b]
            conns = edge.getOutgoing()[grid.net.getEdge(b)]
            assert arc["direction"] == conns[0].getDirection()
            assert arc["weight"] == road.length


def test_route_cost_is_the_sum_of_departure_road_lengths(grid):
    for origin, destination in _routable_pairs(grid, 30, seed=1):
        route = shortest_route(grid, origin, destination)
        assert route.roads[0] == origin and route.roads[-1] == destination
        assert len(route.turns) == len(route.roads) - 1
        assert route.cost == pytest.approx(sum(grid.roads[r].length for r in route.roads[:-1]))
        assert all(grid.graph.has_edge(a, b) for a, b in zip(route.roads, route.roads[1:]))
        assert route.cost == pytest.approx(nx.dijkstra_path_length(grid.graph, origin, destination))


def test_costs_equal_sumolib_get_shortest_path(grid, grid_path):
    net = sumolib.net.readNet(str(grid_path))  # without internal lanes: sumolib sums lane lengths only
    for origin, destination in _routable_pairs(grid, 40, seed=2):
        route = shortest_route(grid, origin, destination, weight="lane_length")
        edges, cost = net.getShortestPath(net.getEdge(origin), net.getEdge(destination))
        # sumolib counts the destination road too; Fig. 2 counts departure roads only
        assert route.cost == pytest.approx(cost - net.getEdge(destination).getLength())
        assert len(route.roads) == len(edges)


def test_route_to_itself(fig1):
    route = shortest_route(fig1, "r11", "r11")
    assert route.roads == ("r11",) and route.turns == () and route.cost == 0


def test_route_cli_json(capsys):
    assert main(["route", "r11", "r15", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"route", "turns", "cost"}
    assert out["route"][0] == "r11" and out["route"][-1] == "r15"
    assert len(out["turns"]) == len(out["route"]) - 1


def test_route_cli_text(grid_path, capsys):
    assert main(["route", "--net", str(grid_path), "r2", "r3"]) == 0
    assert capsys.readouterr().out.splitlines() == ["r2 -s-> r3", "cost 100 m"]


def test_route_cli_takes_road_ids_that_start_with_a_dash(tmp_path, capsys):
    """SUMO names a road's reverse `-E0` (netedit; OSM: `-318210371#2`): such ids are roads on the
    command line, not options (they had failed with "unrecognized arguments"); a mistyped long
    option is still one clear error."""
    from netbuild import plain_network

    nodes = '<nodes><node id="A" x="0" y="0"/><node id="B" x="100" y="0"/><node id="C" x="200" y="0"/></nodes>'
    edges = ('<edges><edge id="E0" from="A" to="B"/><edge id="-E0" from="B" to="A"/>'
             '<edge id="E1" from="B" to="C"/><edge id="-E1" from="C" to="B"/></edges>')
    network = plain_network(tmp_path, "dash", nodes, edges)
    assert main(["route", "--net", str(network.path), "-E1", "-E0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["route"] == ["-E1", "-E0"]
    with pytest.raises(SystemExit) as stop:
        main(["route", "--net", str(network.path), "-E1", "-E0", "--jsonn"])
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1 and err[0].startswith("error: ") and "--jsonn" in err[0]


# --- errors ---


def _cli_error(capsys, argv):
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "Traceback" not in captured.err
    return lines[0]


def test_unknown_road_suggests_close_names(fig1, capsys):
    with pytest.raises(UnknownRoadError, match="did you mean.*r11"):
        shortest_route(fig1, "r111", "r15")
    assert "r1" in _cli_error(capsys, ["route", "r1x", "r15"])


def test_no_route(fig1, capsys):
    dead_end = next(r for r in fig1.graph if fig1.graph.out_degree(r) == 0)
    with pytest.raises(NoRouteError):
        shortest_route(fig1, dead_end, "r15")
    assert "no route" in _cli_error(capsys, ["route", dead_end, "r15"])


def test_missing_network_file(tmp_path, capsys):
    with pytest.raises(NetworkError, match="not found"):
        load_network(tmp_path / "absent.net.xml")
    _cli_error(capsys, ["route", "--net", str(tmp_path / "absent.net.xml"), "r1", "r2"])


@pytest.mark.parametrize(
    "text",
    ["<net><edge id='r1'", "not xml at all", '<?xml version="1.0"?><routes></routes>'],
    ids=["truncated", "garbage", "not-a-net"],
)
def test_malformed_network_file(tmp_path, capsys, text):
    path = tmp_path / "bad.net.xml"
    path.write_text(text)
    with pytest.raises(NetworkError):
        load_network(path)
    _cli_error(capsys, ["route", "--net", str(path), "r1", "r2"])


def test_failed_build_leaves_no_files(tmp_path, capsys):
    nodes = (NodeSpec("a", 0, 0, False), NodeSpec("a", 100, 0, False))  # duplicate id
    spec = NetworkSpec("broken", nodes, (RoadSpec("r1", "a", "a", 2),))
    with pytest.raises(NetworkError, match="netconvert failed"):
        build_network(spec, tmp_path / "out")
    assert list((tmp_path / "out").iterdir()) == []


def test_bad_grid_arguments(tmp_path, capsys):
    assert re.search(r"rows, cols >= 1", _cli_error(capsys, ["network", "grid", "--rows", "0", "--cols", "3", "--out", str(tmp_path)]))
    _cli_error(capsys, ["network", "grid", "--rows", "2", "--cols", "2", "--lane-width", "-1", "--out", str(tmp_path)])
    assert not any(tmp_path.iterdir())


def test_edge_accessor_is_the_roads_sumo_edge(fig1):
    for name, road in fig1.roads.items():
        edge = fig1.edge(name)
        assert edge.getID() == road.edge_id and len(edge.getLanes()) == road.num_lanes
    with pytest.raises(UnknownRoadError, match="r11"):
        fig1.edge("r111")

"""Planning on the Fig. 1 map: the paper's routes (Figs. 8-9) and r11 -> r15, the lane rule,
parameters, departure options, errors, plan.json and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planning_properties import check_plan
from sumo_crossroads.cli import main
from sumo_crossroads.errors import NoRouteError, PlanningError, UnknownRoadError
from sumo_crossroads.geometry import Pose, lane_change
from sumo_crossroads.network import PAPER_ROUTES, load_network
from sumo_crossroads.planning import PlannerParams, plan


@pytest.fixture(scope="module")
def fig1():
    return load_network()


def _needed_lane(road, turn: str, current: int) -> int:
    """The paper's rule, from the road's lane count alone: rightmost for r, leftmost for l."""
    if turn == "r":
        return 0
    if turn == "l":
        return road.num_lanes - 1
    return current


@pytest.mark.parametrize("origin,destination", PAPER_ROUTES)
def test_paper_routes_have_the_path_properties(fig1, origin, destination):
    p = plan(fig1, origin, destination)
    check_plan(fig1, p)
    assert p.edges == p.route.roads


@pytest.mark.parametrize("origin,destination", PAPER_ROUTES)
def test_every_90_degree_turn_reaches_kappa_max(fig1, origin, destination):
    p = plan(fig1, origin, destination)
    turns = [m for m in p.maneuvers if m.kind == "turn"]
    assert len(turns) == sum(t in "lr" for t in p.route.turns)
    for m in turns:
        assert m.peak_kappa == pytest.approx(p.params.kappa_max, abs=1e-12)
        _, _, _, kappa = p.path.evaluate(np.linspace(m.s_start, m.s_end, 2001))
        sign = np.sign(kappa[1000])
        assert np.all(kappa * sign >= -1e-12)  # one-sided: a turn, not a wiggle
    # and nowhere else does the path reach it (lane changes of 3 m over 15 m stay near 0.1)
    for m in p.maneuvers:
        if m.kind == "lane_change":
            assert m.peak_kappa < p.params.kappa_max


@pytest.mark.parametrize("origin,destination", PAPER_ROUTES)
def test_lane_changes_exactly_where_the_rule_needs_them(fig1, origin, destination):
    p = plan(fig1, origin, destination)
    roads = p.route.roads
    lane = None
    expected = []  # (road, from lane, to lane), one lane at a time
    for k, name in enumerate(roads[:-1]):
        road = fig1.road(name)
        needed = _needed_lane(road, p.route.turns[k], lane if lane is not None else 0)
        if lane is None:
            lane = needed  # the default departure lane is the one the first maneuver needs
        step = 1 if needed > lane else -1
        expected += [(name, a, a + step) for a in range(lane, needed, step)]
        nxt = fig1.road(roads[k + 1])
        lane = min(needed, nxt.num_lanes - 1) if p.route.turns[k] == "s" else _needed_lane(nxt, p.route.turns[k], 0)
    got = [(m.road, m.from_lane, m.to_lane) for m in p.maneuvers if m.kind == "lane_change"]
    assert got == expected
    # each lane change ends before the turn that needs it begins, with straight line between
    for i, m in enumerate(p.maneuvers):
        if m.kind == "lane_change":
            turn = next(t for t in p.maneuvers[i:] if t.kind == "turn")
            assert m.s_end + p.params.lane_change_gap <= turn.s_start + 1e-9
            assert m.s_end - m.s_start == pytest.approx(lane_change(Pose(0.0, 0.0, 0.0), 3.0, 15.0, 0.2).length)


def test_r11_r15_is_the_tracked_route(fig1):
    p = plan(fig1, "r11", "r15")
    assert p.route.roads == ("r11", "r32", "r5", "r10", "r15")
    assert [m.kind for m in p.maneuvers].count("lane_change") == 1
    assert 450.0 < p.path.length < 500.0  # the paper: about 500 m


def test_maneuvers_tile_the_path(fig1):
    p = plan(fig1, "r11", "r15")
    assert p.maneuvers[0].s_start == 0.0
    assert p.maneuvers[-1].s_end == pytest.approx(p.path.length, abs=1e-9)
    for a, b in zip(p.maneuvers, p.maneuvers[1:]):
        assert b.s_start == pytest.approx(a.s_end, abs=1e-9)
        assert (b.from_road, b.from_lane) == (a.to_road, a.to_lane)


def test_depart_lane_and_pos(fig1):
    # start on the left lane of r1 at 30 m: a lane change to the right lane before the right turn
    p = plan(fig1, "r1", "r6", depart_pos=30.0, depart_lane=1)
    check_plan(fig1, p)
    lane = fig1.net.getEdge("r1").getLane(1)
    x, y, _, _ = p.path.evaluate(0.0)
    shape = np.asarray(lane.getShape())
    direction = (shape[-1] - shape[0]) / np.linalg.norm(shape[-1] - shape[0])
    assert np.dot([x, y] - shape[0], direction) == pytest.approx(30.0, abs=1e-9)
    assert [(m.road, m.from_lane, m.to_lane) for m in p.maneuvers if m.kind == "lane_change"][0] == ("r1", 1, 0)


def test_short_room_shortens_lane_changes_then_fails(fig1):
    lane_len = fig1.net.getEdge("r1").getLane(1).getLength()
    # the right turn at the end of r1 starts 7.07 m before the corner, 7 m past the lane end
    default = lane_change(Pose(0.0, 0.0, 0.0), 3.0, 15.0, 0.2).length
    for pos in (lane_len - 13.0, lane_len - 10.0):
        p = plan(fig1, "r1", "r6", depart_pos=pos, depart_lane=1)
        check_plan(fig1, p)
        lc = next(m for m in p.maneuvers if m.kind == "lane_change")
        assert lc.s_end - lc.s_start < default - 0.5 and lc.peak_kappa <= p.params.kappa_max
        assert p.maneuvers[0].kind == "lane_change"  # no straight left before it
    with pytest.raises(PlanningError, match=r"road r1: .* lane change"):
        plan(fig1, "r1", "r6", depart_pos=lane_len - 4.0, depart_lane=1)


def test_params_change_the_path(fig1):
    wide = plan(fig1, "r11", "r15", PlannerParams(turn_xc=8.0, lane_change_length=25.0))
    check_plan(fig1, wide)
    turns = [m for m in wide.maneuvers if m.kind == "turn"]
    assert all(m.peak_kappa < 0.2 for m in turns)  # xc 8 m: gentler turns (curvature below kappa_max)
    lc = next(m for m in wide.maneuvers if m.kind == "lane_change")
    assert lc.s_end - lc.s_start > 25.0


@pytest.mark.parametrize(
    "kwargs",
    [dict(turn_xc=0.0), dict(kappa_max=-0.2), dict(lane_change_length=math.nan), dict(lane_change_gap=-1.0),
     dict(turn_xc="5"), dict(vclass=""), dict(max_sharpness=0.0), dict(max_sharpness=math.inf)],
)
def test_params_are_validated(kwargs):
    with pytest.raises(ValueError):
        PlannerParams(**kwargs)


def test_params_are_frozen():
    with pytest.raises(AttributeError):
        PlannerParams().turn_xc = 3.0


def test_errors(fig1):
    with pytest.raises(UnknownRoadError):
        plan(fig1, "r11", "r99")
    with pytest.raises(NoRouteError):
        plan(fig1, "r15", "r1")  # r1 starts at a dead end: nothing leads onto it
    with pytest.raises(PlanningError, match="departure lane 5"):
        plan(fig1, "r11", "r15", depart_lane=5)
    with pytest.raises(PlanningError, match="departure position"):
        plan(fig1, "r11", "r15", depart_pos=1000.0)
    with pytest.raises(PlanningError, match="junction .*kappa_max"):
        plan(fig1, "r11", "r15", PlannerParams(kappa_max=0.1))  # xc 5 m cannot turn 90 degrees


def test_json_and_cli(fig1, tmp_path, capsys):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    assert main(["plan", "r11", "r15", "--out", str(out), "--plot", str(png)]) == 0
    assert "lane_change" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert set(data) >= {"route", "maneuvers", "params", "samples"}
    assert data["route"]["route"] == ["r11", "r32", "r5", "r10", "r15"]
    assert data["route"]["edges"] == data["route"]["route"]
    samples = data["samples"]
    assert set(samples) == {"s", "x", "y", "theta", "kappa"}
    s = np.array(samples["s"])
    assert np.allclose(np.diff(s)[:-1], 0.1) and s[-1] == pytest.approx(data["length"])
    assert max(map(abs, samples["kappa"])) <= 0.2 + 1e-9
    lc = next(m for m in data["maneuvers"] if m["kind"] == "lane_change")
    assert lc["from"]["label"] == "lambda_10-2" and lc["to"]["label"] == "lambda_10-1"
    assert data["params"]["kappa_max"] == 0.2
    assert png.stat().st_size > 10_000


def test_cli_errors_leave_no_output(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", "r11", "r99", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: unknown road")
    assert main(["plan", "r11", "r15", "--kappa-max", "0.1", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: junction")
    assert not out.exists() and list(tmp_path.iterdir()) == []

"""Turnarounds: a dead-end street (netconvert's turnaround at the dead end is the only way back)
gets a forward U-turn where it is wide and a three-point turn where it is narrow; both stay in
the corridor with bounded curvature and sharpness, and are tracked piece by piece (reverse
pieces at v < 0) by the closed-loop simulator without SUMO."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planning_properties import check_integrals, check_plan
from sumo_crossroads.cli import main
from sumo_crossroads.control import MpcParams, track, track_geared
from sumo_crossroads.errors import GeometryError, PlanningError
from sumo_crossroads.geometry import GearedPath, Path, Pose, three_point_turn, u_turn
from sumo_crossroads.network import build_dead_end, load_network
from sumo_crossroads.planning import PlannerParams, plan

TRACK_TOL_M = 0.2


@pytest.fixture(scope="module")
def dead_ends(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dead_end")
    return {n: load_network(build_dead_end(tmp, lanes=n)) for n in (1, 2, 3)}


def _maneuver(p, kind):
    return [m for m in p.maneuvers if m.kind == kind]


@pytest.mark.parametrize("lanes, kind", [(3, "u_turn"), (2, "multi_point_turn"), (1, "multi_point_turn")])
def test_dead_end_turnaround_kind_and_properties(dead_ends, lanes, kind):
    net = dead_ends[lanes]
    assert net.graph["in"]["out"]["direction"] == "t"
    p = plan(net, "in", "out")
    assert p.route.roads == ("in", "out")
    (m,) = _maneuver(p, kind)
    assert m.junction == "J1" and m.from_road == "in" and m.to_road == "out"
    check_plan(net, p)  # kappa, sharpness, heading and position integrals, corridor, lane ends
    if kind == "u_turn":
        assert isinstance(p.path, Path)
    else:
        assert isinstance(p.path, GearedPath) and p.path.gears == (1, -1, 1)
        # the cusps: the vehicle's heading continuous, the direction of travel reversed
        for s_c in p.path.cusps:
            before, after = p.path.evaluate(np.array([s_c - 1e-6, s_c + 1e-6]))[:3], None
            x, y, theta = before
            assert math.hypot(x[1] - x[0], y[1] - y[0]) < 1e-5 and abs(theta[1] - theta[0]) < 1e-5
            assert p.path.gear_at(s_c - 1e-3) == -p.path.gear_at(s_c + 1e-3)


def test_turnaround_geometry_ends_on_the_far_line_with_g2_pieces():
    start = Pose(3.0, -2.0, 0.4)
    for lateral in (3.2, -3.2):
        band = (-1.6, 4.8) if lateral > 0 else (-4.8, 1.6)
        g = three_point_turn(start, lateral, 0.0, band, 0.2, 0.3)
        e = g.end_pose
        c, s = math.cos(start.theta), math.sin(start.theta)
        assert -s * (e.x - start.x) + c * (e.y - start.y) == pytest.approx(lateral, abs=1e-9)
        assert math.remainder(e.theta - start.theta - math.pi, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        samples = g.sample(0.05)
        check_integrals(*samples, max_sharpness=0.3, gear=g.gear_at(samples[0]))
        _, x, y, _, _ = samples
        lat = -s * (x - start.x) + c * (y - start.y)
        assert band[0] - 1e-9 <= lat.min() and lat.max() <= band[1] + 1e-9
        for piece, _ in g.pieces:  # each piece G2: zero curvature at both ends, continuous inside
            k = [(q.kappa_start, q.kappa_end) for q in piece.primitives]
            assert abs(k[0][0]) < 1e-12 and abs(k[-1][1]) < 1e-12
            assert max(abs(a[1] - b[0]) for a, b in zip(k, k[1:])) < 1e-12
    u = u_turn(start, 12.0, 0.0, 0.2, 0.3, 5.0)
    assert max(abs(q.sigma) for q in u.primitives) <= 0.3 * (1 + 1e-6)
    with pytest.raises(GeometryError, match="U-turn needs .* m between the lanes"):
        u_turn(start, 6.0, 0.0, 0.2, 0.3, 5.0)
    with pytest.raises(GeometryError, match="does not fit"):
        three_point_turn(start, 1.0, 0.0, (-0.5, 1.5), 0.2, 0.3)


@pytest.mark.parametrize("lanes, model", [(3, "paper"), (3, "bicycle"), (2, "paper"), (2, "bicycle"), (1, "paper"),
                                          (1, "bicycle")])
def test_dead_end_plan_is_tracked_on_every_piece(dead_ends, lanes, model):
    p = plan(dead_ends[lanes], "in", "out")
    results = track_geared(p.path, 3.0, model)
    pieces = p.path.pieces if isinstance(p.path, GearedPath) else ((p.path, 1),)
    assert len(results) == len(pieces)
    for r, (piece, gear) in zip(results, pieces):
        assert r.reached_end and r.failed_solves == 0
        assert np.all(np.sign(r.v) == gear)  # reverse pieces driven at v < 0
        assert r.max_abs_error <= TRACK_TOL_M, (gear, r.max_abs_error)
    for r in results[:-1]:  # a standstill at each cusp: braking to a creep at the piece's end
        assert abs(r.v[-1]) <= 0.5


def test_reverse_needs_the_longer_horizon_under_the_papers_model():
    """The paper's model reversing has a right-half-plane zero: N = 5 diverges, N = 10 holds."""
    line = Path.line(Pose(0.0, 0.0, 0.0), 30.0)
    short = track(line, 2.0, "paper", gear=-1, initial_offset=0.3, mpc=MpcParams(horizon=5), max_time_s=20.0)
    longer = track(line, 2.0, "paper", gear=-1, initial_offset=0.3, mpc=MpcParams(horizon=10))
    assert short.max_abs_error > 1.0
    assert longer.reached_end and abs(longer.lateral_error[-10:]).max() < 0.05


def test_route_without_turnaround_is_preferred(dead_ends):
    net = dead_ends[1]
    p = plan(net, "side", "in")  # no turnaround needed
    assert "t" not in p.route.turns


def test_plan_json_has_gears(dead_ends, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", "in", "out", "--net", str(dead_ends[1].path), "--out", str(out)]) == 0
    assert "multi_point_turn" in capsys.readouterr().out
    samples = json.loads(out.read_text())["samples"]
    gear = np.array(samples["gear"])
    assert set(gear.tolist()) == {1, -1} and len(gear) == len(samples["s"])
    s, x, y, theta, kappa = (np.array(samples[k]) for k in ("s", "x", "y", "theta", "kappa"))
    check_integrals(s, x, y, theta, kappa, PlannerParams().max_sharpness, gear)
    out2 = tmp_path / "u.json"
    assert main(["plan", "in", "out", "--net", str(dead_ends[3].path), "--out", str(out2)]) == 0
    assert "gear" not in json.loads(out2.read_text())["samples"]


def test_turnaround_refused_with_numbers_when_nothing_fits(dead_ends):
    with pytest.raises(PlanningError, match=r"junction J1: turnaround from road in to road out does not fit: .*m"):
        plan(dead_ends[1], "in", "out", PlannerParams(kappa_max=0.08))


def test_turnaround_across_a_median_is_a_multi_point_turn_in_the_junction():
    """SUMO's fokr_bs demo: the divided roads end at the map's edge, a median between the two
    directions (lane centre lines 4.4 m apart, a U-turn needs 10.7 m); the turnaround is a
    three-point turn that crosses the median beyond the lanes' ends, where the connection's
    internal lane runs, and stays on the lanes and in the junction everywhere else."""
    from sumo_crossroads.network import sumo_example_networks

    net = load_network(sumo_example_networks() / "fokr_bs_demo" / "fokr_bs.net.xml.gz")
    p = plan(net, "1.16", "-1")
    (m,) = _maneuver(p, "multi_point_turn")
    assert m.junction == "4.begin" and (m.from_road, m.to_road) == ("4", "-4")
    check_plan(net, p, heading_tol=0.05, on_lane_tol=0.05)
    assert isinstance(p.path, GearedPath) and p.path.gears.count(-1) == 1
    lane_end = np.asarray(net.edge("4").getLanes()[-1].getShape(), float)[-1, :2]
    _, x, y, _, _ = p.path.sample(0.1)
    u = np.asarray(net.edge("4").getLanes()[-1].getShape(), float)[-1, :2] - \
        np.asarray(net.edge("4").getLanes()[-1].getShape(), float)[-2, :2]
    along = (np.c_[x, y] - lane_end) @ (u / np.hypot(*u))
    assert along.max() > 0.0  # it reaches beyond the lane's end, into the junction

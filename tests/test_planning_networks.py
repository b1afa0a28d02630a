"""Planning on other networks: generated grids of other sizes, netgenerate spider networks (junction
angles other than 90 degrees) and SUMO's example networks (real roads, curved lanes). A sweep of
random routes: each either gives a path with the properties of planning_properties.check_plan or
raises PlanningError with a reason; nothing else."""

from __future__ import annotations

import random

import pytest

from planning_properties import check_plan
from sumo_crossroads.errors import NoRouteError, PlanningError
from sumo_crossroads.network import build_grid, build_random, build_spider, load_network, sumo_example_networks
from sumo_crossroads.planning import plan
from sumo_crossroads.planning.lanes import drivable_lanes


EXAMPLES = ["cross/cross.net.xml", "grid6/grid6.net.xml", "square/square.net.xml", "kuehne/kuehne.net.xml",
            "A10KW/osm.net.xml", "fkk_in/ingolstadt.net.xml.gz"]


@pytest.fixture(scope="module")
def networks(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("nets")
    nets = {
        "grid 3x5": load_network(build_grid(tmp / "g35", 3, 5)),
        "grid 2x2, 3 lanes, 60 m": load_network(build_grid(tmp / "g22", 2, 2, length=60.0, lanes=3)),
        "spider 5 arms": load_network(build_spider(tmp, 5, 3)),
        "spider 7 arms": load_network(build_spider(tmp, 7, 2)),
        "spider 6 arms, turnarounds": load_network(build_spider(tmp, 6, 2, turnarounds=True)),
        "netgenerate rand": load_network(build_random(tmp, 4)),
    }
    for rel in EXAMPLES:
        nets[rel] = load_network(sumo_example_networks() / rel)
    return nets


def _sweep(network, count: int, seed: int) -> tuple[int, int, list[str]]:
    rng = random.Random(seed)
    names = sorted(r for r in network.roads if drivable_lanes(network, r))
    planned = failed = 0
    reasons = []
    for _attempt in range(50 * count):  # pairs without a route are drawn again, but not forever
        if planned + failed == count:
            break
        origin, destination = rng.sample(names, 2)
        try:
            p = plan(network, origin, destination)
        except NoRouteError:
            continue
        except PlanningError as exc:
            message = str(exc)
            assert message and (origin in message or destination in message or "road" in message or "junction" in message)
            failed += 1
            reasons.append(message)
            continue
        check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
        planned += 1
    assert planned + failed == count, f"only {planned + failed} routable pairs in {50 * count} draws"
    return planned, failed, reasons


@pytest.mark.parametrize("name", ["grid 3x5", "grid 2x2, 3 lanes, 60 m"])
def test_generated_grids_plan_every_route(networks, name):
    network = networks[name]
    planned, failed, reasons = _sweep(network, 25, seed=3)
    assert failed == 0, reasons[:3]
    # exact geometry on axis-aligned grids: headings along the lanes to rounding
    rng = random.Random(5)
    names = sorted(network.roads)
    for _ in range(5):
        try:
            p = plan(network, *rng.sample(names, 2))
        except NoRouteError:
            continue
        check_plan(network, p)


@pytest.mark.parametrize("name", ["spider 5 arms", "spider 7 arms", "spider 6 arms, turnarounds", "netgenerate rand",
                                  *EXAMPLES])
def test_sweep_random_routes(networks, name):
    planned, failed, _ = _sweep(networks[name], 25, seed=11)
    assert planned > 0  # every network plans some of its routes


def test_turnaround_routes_are_planned_on_square(networks):
    """game/square: every other random route turns around (refused before turnarounds were
    planned); those routes now get a turnaround maneuver with all the path properties."""
    network = networks["square/square.net.xml"]
    rng = random.Random(7)
    names = sorted(r for r in network.roads if drivable_lanes(network, r))
    kinds = set()
    for _ in range(40):
        try:
            p = plan(network, *rng.sample(names, 2))
        except NoRouteError:
            continue
        check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
        kinds |= {m.kind for m in p.maneuvers if "t" in p.route.turns}
    assert kinds & {"u_turn", "multi_point_turn"}


def test_spider_turns_at_other_angles(networks):
    """A spider network's junctions are not right angles: its turns deflect by other angles and
    stay within kappa_max."""
    network = networks["spider 7 arms"]
    rng = random.Random(2)
    names = sorted(network.roads)
    deflections = set()
    for _ in range(30):
        try:
            p = plan(network, *rng.sample(names, 2))
        except (NoRouteError, PlanningError):
            continue
        for m in p.maneuvers:
            if m.kind == "turn":
                _, _, theta, _ = p.path.evaluate([m.s_start, m.s_end])
                deflections.add(round(abs(theta[1] - theta[0]), 2))
                assert m.peak_kappa <= p.params.kappa_max + 1e-12
    assert any(abs(d - 1.5708) > 0.1 for d in deflections), deflections


def test_shrink_turn_takes_the_largest_clean_xc_above_the_floor():
    """shrink_turn on a 90 degree corner with a corridor of radius R around the corner: the turn
    then starts and ends at most R from the corner, so the largest clean T is R (T = xc / cos 45)."""
    import math

    import numpy as np

    from sumo_crossroads.planning.legs import Joint, Leg, joint_turn, shrink_turn

    kappa_max = 0.2
    corner = np.array([50.0, 0.0])

    def legs_and_joints():
        a = Leg(np.array([0.0, 0.0]), np.array([1.0, 0.0]), "a", (0,), (0.0,), 0.0, 50.0)
        b = Leg(corner.copy(), np.array([0.0, 1.0]), "b", (0,), (0.0,), 0.0, 50.0)
        c = math.cos(math.pi / 4)
        j = Joint("turn", math.pi / 2, None, "J", T=5.0 / c, T_min=1.001 * math.sin(math.pi / 4) / kappa_max / c)
        return [a, b], [j]

    for radius in (6.0, 5.2, 7.0):
        legs, joints = legs_and_joints()

        def leaves(path):
            _, x, y, _, _ = path.sample(0.05)
            return bool(np.hypot(x - corner[0], y - corner[1]).max() > radius)

        assert shrink_turn(legs, joints, 0, kappa_max, leaves)
        T = joints[0].T
        assert joints[0].T_min < T <= radius and radius - T < 0.02, (radius, T)
        turn = joint_turn(legs, joints, 0, T, kappa_max)
        assert not leaves(turn) and max(abs(p.kappa_end) for p in turn.primitives) <= kappa_max + 1e-12
    legs, joints = legs_and_joints()
    before = joints[0].T
    assert not shrink_turn(legs, joints, 0, kappa_max, lambda p: True)  # nothing clean: unchanged
    assert joints[0].T == before


def test_junction_turn_whose_corner_is_off_the_junction_goes_through_it(networks):
    """grid6: the incoming and outgoing lane lines of a partial left turn meet inside the incoming
    lane and their corner's turn cuts the lane's edge; the turn is split at the lanes' ends."""
    from sumo_crossroads.network import shortest_route
    from sumo_crossroads.planning import PlannerParams

    network = networks["grid6/grid6.net.xml"]
    p = plan(network, "bottom_in", "0/0toleft0", PlannerParams(reroutes=0))
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert p.route.roads == shortest_route(network, "bottom_in", "0/0toleft0").roads
    first = [m for m in p.maneuvers if m.junction == p.lane_plan.junctions[0].junction]
    assert [m.kind for m in first].count("turn") == 2


def test_lane_change_moves_before_a_road_too_short_for_it(networks):
    """A10KW: road 253109040 (8.8 m) cannot hold the lane change the turn after it needs; the
    change is made on the road before, whose lane continues into the needed lane."""
    from sumo_crossroads.planning import PlannerParams

    network = networks["A10KW/osm.net.xml"]
    p = plan(network, "151495018", "253109044", PlannerParams(reroutes=0))
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    roads = {r.road: r for r in p.lane_plan.roads}
    short = roads["253109040"]
    k = p.route.roads.index("253109040")
    before = p.lane_plan.roads[k - 1]
    assert short.entry_lane == short.exit_lane and before.exit_lane != before.entry_lane
    assert p.lane_plan.junctions[k - 1].to_lane == short.exit_lane
    changes = [m.road for m in p.maneuvers if m.kind == "lane_change"]
    assert "253109040" not in changes and before.road in changes


def test_reroute_around_a_turn_that_cannot_stay_on_the_lanes(tmp_path, monkeypatch):
    """spider 5 x 3 with one lane per road: the shortest route's 126 degree turn at B4 cannot be
    driven within kappa_max on the lane's centre lines (nor taken wide, there being one lane);
    taken to the outside within the lane it can. Without that (no room to the outside), plan()
    takes the shortest route avoiding it, or raises with reroutes=0."""
    import sumo_crossroads.planning.planner as planner
    from sumo_crossroads.network import shortest_route
    from sumo_crossroads.planning import PlannerParams

    network = load_network(build_spider(tmp_path, 5, 3, lanes=1))
    shortest = shortest_route(network, "A1B4", "A1B5")
    direct = plan(network, "A1B4", "A1B5", PlannerParams(reroutes=0))
    check_plan(network, direct, heading_tol=0.05, on_lane_tol=0.05)
    assert direct.route.roads == shortest.roads and any(m.kind == "lane_shift" for m in direct.maneuvers)
    monkeypatch.setattr(planner, "_SHIFTS_M", (0.01,))
    with pytest.raises(PlanningError, match="leaves the lanes .* junction B4"):
        plan(network, "A1B4", "A1B5", PlannerParams(reroutes=0))
    p = plan(network, "A1B4", "A1B5")
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
    assert ("A1B4", shortest.roads[1]) not in set(zip(p.route.roads, p.route.roads[1:]))
    assert p.route.cost >= shortest.cost
    with pytest.raises(ValueError, match="reroutes"):
        PlannerParams(reroutes=-1)


def test_a_junction_crossed_twice_keeps_both_turns_near_their_internal_lanes(tmp_path):
    """netgenerate's spider (5 arms, 2 rings), B1C1 -> C2C1: the route crosses C2 twice, by a left
    turn and at its end by a right turn, which is shifted to the outside of its turn to stay
    within the lanes. The planner keys that shift by the junction, so the left turn was shifted
    too, and a shifted junction was left out of the check of how far a path runs from its
    internal lane: the left turn ran up to 6 m from it, off SUMO's road (SUMO then had the ego on
    the turn's second part behind where it was, and its follower drove into it). Both turns are
    now checked and the left one is sized to its lanes: both keep within SUMO's limit for a
    vehicle on its lane, half the lane's width and half the body's from its centre line."""
    from sumo_crossroads.control.vehicle import VehicleParams
    from sumo_crossroads.planning.via_check import deviation_from_internal_lane

    network = load_network(build_spider(tmp_path, 5, 2))
    p = plan(network, "B1C1", "C2C1")
    turns = [m for m in p.maneuvers if m.junction == "C2"]
    assert len(turns) == 2
    for m in turns:
        lane_width = network.edge(m.from_road).getLane(m.from_lane).getWidth()
        limit = 0.5 * (lane_width + VehicleParams().width_m)
        assert deviation_from_internal_lane(network, p.path, m) < limit, (m, limit)

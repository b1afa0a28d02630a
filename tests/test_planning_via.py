"""The via repair: at a junction named in `via` the legs follow the connection's internal lane
(SUMO's via lane) instead of meeting at one corner; the path keeps every property and runs
along that internal lane through the junction."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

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
    corner = plan(network, "26216780#1", "256366928#0", PlannerParams(max_via_deviation_m=1e9, near_lane_clearance_m=0.0))
    before = {m.junction: deviation_from_internal_lane(network, corner.path, m) for m in corner.maneuvers
              if m.junction == left}
    assert before[left] > 2.0  # the corner turn there is far from its lane
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)


def _arc_corner(R: float, deflection: float):
    """Two legs meeting at the origin (the first along +x) with deflection `deflection` [rad], and
    the lanes' centre line through them: the lines joined by an arc of radius R tangent to both,
    R tan(|deflection| / 2) from the corner (a junction's internal lane bending like a circle)."""
    from sumo_crossroads.planning.legs import Joint, Leg

    T_arc = R * np.tan(0.5 * abs(deflection))
    u_out = np.array([np.cos(deflection), np.sin(deflection)])
    a = Leg(np.array([-100.0, 0.0]), np.array([1.0, 0.0]), "in", (0,), (0.0,), 0.0, 100.0 - T_arc)
    b = Leg(T_arc * u_out, u_out, "out", (0,), (0.0,), 0.0, 100.0)
    a.t1, b.t0 = 100.0, -T_arc  # the corner
    sign = np.sign(deflection)
    centre = np.array([-T_arc, sign * R])
    phi = np.linspace(0.0, abs(deflection), 200)
    arc = centre + R * np.column_stack([np.sin(phi), -sign * np.cos(phi)])
    lanes = np.vstack([[-100.0, 0.0], arc, T_arc * u_out + 100.0 * u_out])
    return [a, b], [Joint("turn", deflection, None, "J")], lanes


@settings(max_examples=15, deadline=None)
@given(R=st.floats(6.0, 30.0), deflection_deg=st.floats(30.0, 120.0), left=st.booleans())
def test_a_corner_turn_fitted_to_its_lane_is_the_nearest_of_all_sizes(R, deflection_deg, left):
    """legs.fit_turn_to against a brute-force scan of 200 sizes: the T it sets is within 1 cm of
    the nearest the turn can come to the lane (arcs of any radius and deflection), and never
    farther than turn_xc's."""
    from sumo_crossroads.geometry.polyline import project_to_polyline
    from sumo_crossroads.planning.legs import fit_turn_to, fit_turns, joint_turn

    params = PlannerParams()
    deflection = np.radians(deflection_deg) * (1 if left else -1)
    legs, joints, lanes = _arc_corner(R, deflection)
    fit_turns(legs, joints, params)
    at_turn_xc = joints[0].T

    def deviation(path):
        x, y, _, _ = path.evaluate(np.linspace(0.0, path.length, 200))
        return float(project_to_polyline(np.column_stack([x, y]), lanes)[0].max())

    def at(T):
        return deviation(joint_turn(legs, joints, 0, T, params.kappa_max, params.max_sharpness))

    fitted = fit_turn_to(legs, joints, 0, params, deviation)
    assert fitted == pytest.approx(at(joints[0].T))
    brute = min(at(float(T)) for T in np.linspace(joints[0].T_min, 60.0, 200))
    assert fitted <= brute + 0.01
    assert fitted <= at(at_turn_xc) + 1e-9


def test_a_wide_junctions_corner_turn_is_sized_to_its_internal_lane(tmp_path):
    """netgenerate rand5, -9 -> -28: turn_xc's corner turn at junction 1 (an 87 degree left turn)
    leaves the connection's lanes by more than max_via_deviation_m. It is now one turn sized to
    them, well within that, where it had followed the internal lane's vertices: three turns at
    kappa_max and max_sharpness, and the steering rate held the ego to 1.3 m/s there."""
    from sumo_crossroads.network import build_random
    from sumo_crossroads.planning.via_check import deviation_from_internal_lane

    network = load_network(build_random(tmp_path, 5))
    corner = plan(network, "-9", "-28", PlannerParams(max_via_deviation_m=1e9))  # turn_xc everywhere
    before = [m for m in corner.maneuvers if m.junction == "1"]
    assert deviation_from_internal_lane(network, corner.path, before[0]) > PlannerParams().max_via_deviation_m
    p = plan(network, "-9", "-28")
    inner = [m for m in p.maneuvers if m.junction == "1"]
    assert [m.kind for m in inner] == ["turn"]
    assert deviation_from_internal_lane(network, p.path, inner[0]) <= 0.5 * p.params.max_via_deviation_m
    s = np.linspace(inner[0].s_start, inner[0].s_end, 400)
    kappa = p.path.evaluate(s)[3]
    assert np.abs(kappa).max() <= 0.8 * p.params.kappa_max
    assert np.abs(np.diff(kappa) / np.diff(s)).max() <= 0.1 * p.params.max_sharpness
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)


@settings(max_examples=60, deadline=None)
@example(points=[(-2.0, -5.0), (-2.0, 5.0), (1.0, 2.05), (1.5, 2.05)], heading=0.0, length=1.0, kappa=0.0)  # the
# near segment (3 m from the path's end) is farther than a left-out one (2.05 m)
@given(points=st.lists(st.tuples(st.floats(-60.0, 60.0), st.floats(-60.0, 60.0)), min_size=2, max_size=12),
       heading=st.floats(-3.1, 3.1), length=st.floats(1.0, 40.0), kappa=st.floats(-0.2, 0.2))
def test_a_paths_deviation_from_lanes_looks_at_the_near_segments_only_and_agrees_with_all(points, heading, length,
                                                                                          kappa):
    """via_check.deviation leaves out the segments far from the path; its answer is the one
    projecting onto every segment (an arc against any polyline, near or far)."""
    from sumo_crossroads.geometry import Arc, Path, Pose
    from sumo_crossroads.geometry.polyline import project_to_polyline
    from sumo_crossroads.planning.via_check import deviation

    shape = np.asarray(points, float)
    if np.hypot(*np.diff(shape, axis=0).T).min() < 1e-3:
        return
    path = Path(Pose(0.0, 0.0, heading), [Arc(length, kappa)])
    x, y, _, _ = path.evaluate(np.linspace(0.0, length, max(int(length / 0.25), 2)))
    full = float(project_to_polyline(np.column_stack([x, y]), shape)[0].max())
    assert deviation(path, shape, 0.0, length) == pytest.approx(full, abs=1e-9)


def test_a_turn_keeps_off_a_lane_sumo_lets_be_driven_beside_it():
    """game/A10KW, -164719876 -> 151495035#1: at the cluster's left turn the opposite left turn's
    internal lane, no foe of the ego's in SUMO, passes 2.05 m from it. The sized turn ran 0.9 m
    off its lane towards it, and two cars turning there touched the ego (SUMO saw no collision:
    the lanes are no foes). The path keeps as far from that lane as its own lane does, less
    NEAR_LANE_SLACK_M; without the check (near_lane_clearance_m = 0) it does not."""
    from sumo_crossroads.network import sumo_example_networks
    from sumo_crossroads.planning.via_check import near_lanes, nearer_to_a_near_lane

    network = load_network(sumo_example_networks() / "A10KW" / "osm.net.xml")
    left = "cluster_1643085231_21432440_32500280_32500282"
    plans = {c: plan(network, "-164719876", "151495035#1", PlannerParams(near_lane_clearance_m=c)) for c in (2.1, 0.0)}
    turns = {c: [m for m in p.maneuvers if m.junction == left and m.kind in ("turn", "s_curve")] for c, p in plans.items()}
    assert turns[2.1] and turns[0.0]
    assert any(near_lanes(network, m, 2.1) for m in turns[2.1])
    assert not any(nearer_to_a_near_lane(network, plans[2.1].path, m, 2.1) for m in turns[2.1])
    assert any(nearer_to_a_near_lane(network, plans[0.0].path, m, 2.1) for m in turns[0.0])
    check_plan(network, plans[2.1], heading_tol=0.05, on_lane_tol=0.05)

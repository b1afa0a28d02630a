"""The ego's own body-contact check (sim.contact): the separating-axis gap of two bodies against
an independent computation (the area of their intersection by polygon clipping, and the distance
between their outlines), and in SUMO a car driving through the ego inside an unregulated junction,
which SUMO's collision check does not report, recorded and counted as the ego's collision."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from netbuild import unregulated_crossroads

import sumo_crossroads
from sumo_crossroads.sim.contact import body_corners, separation_m
from sumo_crossroads.sim.scenario import unseen_contacts


def _clip_area(subject: np.ndarray, clip: np.ndarray) -> float:
    """Area of the intersection of convex polygons (counter-clockwise or not): Sutherland-Hodgman."""
    def side(p, a, b):
        return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])

    e0, e1 = clip[1] - clip[0], clip[2] - clip[1]
    orient = 1.0 if e0[0] * e1[1] - e0[1] * e1[0] > 0 else -1.0
    out = list(subject)
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        pts, out = out, []
        for j in range(len(pts)):
            p, q = pts[j], pts[(j + 1) % len(pts)]
            sp, sq = orient * side(p, a, b), orient * side(q, a, b)
            if sp >= 0:
                out.append(p)
            if sp * sq < 0:
                out.append(p + (q - p) * (sp / (sp - sq)))
        if not out:
            return 0.0
    poly = np.array(out)
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _outline_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The least distance between the outlines of polygons a and b (corner to edge, both ways)."""
    def point_segment(p, s0, s1):
        d = s1 - s0
        t = min(max(float(np.dot(p - s0, d) / np.dot(d, d)), 0.0), 1.0)
        return float(np.hypot(*(p - s0 - t * d)))

    return min(point_segment(p, poly[i], poly[(i + 1) % 4]) for p_set, poly in ((a, b), (b, a))
               for p in p_set for i in range(4))


bodies = st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(0, 360), st.floats(2, 12), st.floats(1, 3))


@settings(max_examples=300, deadline=None)
@given(bodies, bodies)
def test_the_separating_axis_gap_agrees_with_the_clipped_area_and_bounds_the_distance(one, other):
    a, b = body_corners(*one), body_corners(*other)
    gap = separation_m(a, b)
    area = _clip_area(a, b)
    if gap < -1e-6:
        assert area > 0.0
    elif gap > 1e-6:
        assert area == 0.0
        assert _outline_distance(a, b) >= gap - 1e-9


def _point_to_outline(p: np.ndarray, poly: np.ndarray) -> float:
    """The distance from point p to convex polygon poly: 0 inside (on one side of every edge),
    else the least distance to its edges."""
    edges = [(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
    sides = [(b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) for a, b in edges]
    if all(x >= 0 for x in sides) or all(x <= 0 for x in sides):
        return 0.0
    out = []
    for a, b in edges:
        t = min(max(float(np.dot(p - a, b - a) / np.dot(b - a, b - a)), 0.0), 1.0)
        out.append(float(np.hypot(*(p - a - t * (b - a)))))
    return min(out)


@settings(max_examples=200, deadline=None)
@given(bodies, st.lists(st.tuples(st.floats(-15, 15), st.floats(-15, 15)), min_size=1, max_size=8))
def test_the_distance_from_a_body_to_points_agrees_with_the_distance_to_its_outline(body, points):
    """distance_to_bodies (a body by its centre and heading) against the corners' outline: the
    least distance of the points to its edges, 0 for a point inside."""
    from sumo_crossroads.sim.contact import distance_to_bodies

    x, y, angle, length, width = body
    corners = body_corners(x, y, angle, length, width)
    heading = np.radians(90.0 - angle)
    centre = np.array([x, y]) - 0.5 * length * np.array([np.cos(heading), np.sin(heading)])
    pts = np.array(points, dtype=float)
    got = float(distance_to_bodies(pts, centre[None, :], np.array([heading]), length, width)[0])
    want = min(_point_to_outline(p, corners) for p in pts)
    assert abs(got - want) < 1e-6


def test_body_corners_put_the_front_bumper_at_the_position_and_the_body_behind_it():
    corners = body_corners(10.0, 5.0, 90.0, 4.5, 1.8)  # heading east
    assert np.allclose(corners, [[10.0, 5.9], [10.0, 4.1], [5.5, 4.1], [5.5, 5.9]])


def test_a_car_driving_through_the_ego_in_an_unregulated_junction_is_its_collision(tmp_path):
    """At an unregulated crossroads no internal lane is a foe of another, and SUMO's collision
    check (junctions included) reports nothing when a car drives through the ego there. A car is
    put on the crossing road just before the junction once the ego is inside (too late for it to
    yield): the ego's own check records the contact, and it counts as a collision of the ego."""
    network = unregulated_crossroads(tmp_path)
    sumo_rows = []
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log",
                                     "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "a", "b", network=network, depart_pos=270.0)
        sim.route.add("cross", ["n", "s"])
        added = False
        while sim.simulation.getTime() < 120.0:
            sim.simulationStep()
            sumo_rows += [c for c in sim.simulation.getCollisions() if "ego" in (c.collider, c.victim)]
            if not ego.step():
                break
            if not added and sim.vehicle.getLaneID("ego").startswith(":") and sim.vehicle.getLanePosition("ego") > 1.0:
                length = sim.lane.getLength("n_0")
                sim.vehicle.add("c", "cross", depart="now", departPos=repr(length - 6.0), departSpeed="8")
                sim.vehicle.setSpeedMode("c", 0)  # it keeps its speed
                sim.vehicle.setSpeed("c", 8.0)
                added = True
    assert added and ego.arrived
    assert sumo_rows == []  # SUMO saw nothing
    contacts = ego.body_contacts.contacts
    assert [c["foe"] for c in contacts] == ["c"] and contacts[0]["depth_m"] > 0.5
    assert contacts[0]["lane"].startswith(":J") and contacts[0]["foe_lane"].startswith(":J")
    unseen = unseen_contacts(contacts, [])
    assert len(unseen) == 1 and unseen[0]["collider"] == "c" and unseen[0]["victim"] == "ego"
    # a contact SUMO reported too is not counted twice
    assert unseen_contacts(contacts, [{"collider": "c", "victim": "ego", "time": str(contacts[0]["time"] + 0.5)}]) == []


def test_a_car_driving_into_the_ego_in_its_multi_point_turn_is_its_collision(tmp_path):
    """In a three-point turn through a junction SUMO is shown the ego waiting at the line (its
    followers stop behind it) while it sweeps the junction: a car put on the road from the other
    side once the ego reverses, driving on at 8 m/s whatever is ahead, runs into the ego's real
    body, and the ego's own check records it there, in the junction, although SUMO's picture of
    the ego is on its road before it."""
    from netbuild import street_with_turnaround

    network = street_with_turnaround(tmp_path, "street", "priority", east_m=300.0, through=True)
    with sumo_crossroads.simulation(["-n", str(network.path), "--step-length", "0.05", "--no-step-log",
                                     "--collision.check-junctions", "--collision.action", "warn"]) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "out", "in", network=network, depart_pos=200.0)
        assert ego.driver.path.gears == (1, -1, 1)
        sim.route.add("oncoming", ["inw", "in"])
        added, held_then = False, None
        while sim.simulation.getTime() < 120.0:
            sim.simulationStep()
            if not ego.step():
                break
            if not added and ego.driver.speed_mps < -0.5:
                held_then = (sim.vehicle.getLaneID("ego"), ego.safety.held_at)
                length = sim.lane.getLength("inw_0")
                sim.vehicle.add("c", "oncoming", depart="now", departPos=repr(length - 8.0), departSpeed="8")
                sim.vehicle.setSpeedMode("c", 0)  # it keeps its speed
                sim.vehicle.setSpeed("c", 8.0)
                added = True
    assert added and held_then[0] == "out_0" and held_then[1][0].startswith(":J0_"), held_then
    contacts = ego.body_contacts.contacts
    assert [c["foe"] for c in contacts] == ["c"] and contacts[0]["lane"].startswith(":J0_"), contacts

"""Bounded sharpness: every clothoid's |d kappa / d s| <= max_sharpness (no curvature steps), the
bound's geometry (min_xc, min_lane_change_length) is tight, and the planner keeps it on real
networks or refuses with the numbers."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planning_properties import check_integrals, check_plan
from sumo_crossroads.errors import GeometryError, NoRouteError, PlanningError
from sumo_crossroads.geometry import (Arc, Line, Path, Pose, lane_change, min_lane_change_length, min_xc,
                                      solve_half_turn, turn)
from sumo_crossroads.network import build_spider, load_network, sumo_example_networks
from sumo_crossroads.planning import PlannerParams, plan
from sumo_crossroads.planning.lanes import drivable_lanes


@settings(max_examples=200, deadline=None)
@given(delta=st.floats(1e-3, math.pi / 2 - 1e-3), kappa_max=st.floats(0.05, 1.0), sigma=st.floats(0.01, 5.0))
def test_min_xc_is_the_sharpness_bound(delta, kappa_max, sigma):
    xc = min_xc(delta, kappa_max, sigma)
    floor = math.sin(delta) / kappa_max
    above = solve_half_turn(delta, max(xc, floor) * (1 + 1e-6), kappa_max)
    assert above.sigma <= sigma * (1 + 1e-6)
    if xc * (1 - 1e-4) > floor * (1 + 1e-4):  # just below the bound (and feasible for kappa_max): too sharp
        assert solve_half_turn(delta, xc * (1 - 1e-4), kappa_max).sigma > sigma


@settings(max_examples=100, deadline=None)
@given(offset=st.floats(0.1, 10.0), kappa_max=st.floats(0.05, 1.0), sigma=st.floats(0.01, 5.0))
def test_min_lane_change_length_is_the_bound(offset, kappa_max, sigma):
    length = min_lane_change_length(offset, kappa_max, sigma)
    p = lane_change(Pose(0.0, 0.0, 0.0), offset, length, kappa_max, sigma)
    assert max(abs(q.sigma) for q in p.primitives) <= sigma * (1 + 1e-6)
    assert max(abs(q.kappa_start) for q in p.primitives) <= kappa_max * (1 + 1e-9)
    assume(length > 1e-3)  # else any length fits (an offset beyond 4 / kappa_max turns sideways at once)
    shorter = length * (1 - 1e-3)
    if 4 * offset / (shorter**2 + offset**2) < kappa_max:
        with pytest.raises(GeometryError, match="sharpness"):
            lane_change(Pose(0.0, 0.0, 0.0), offset, shorter, kappa_max, sigma)


def test_turn_refuses_sharp_clothoids_with_the_numbers():
    floor = math.sin(math.pi / 4) / 0.2
    with pytest.raises(GeometryError, match=r"sharpness .* exceeds max_sharpness = 0.3 .*needs xc >= 3.77"):
        turn(Pose(0.0, 0.0, 0.0), math.pi / 2, floor * 1.001, 0.2, 0.3)
    p = turn(Pose(0.0, 0.0, 0.0), math.pi / 2, min_xc(math.pi / 4, 0.2, 0.3) * 1.001, 0.2, 0.3)
    assert max(abs(q.sigma) for q in p.primitives) <= 0.3


def test_checker_finds_a_curvature_step_and_a_heading_mismatch():
    step = Path(Pose(0.0, 0.0, 0.0), [Line(5.0), Arc(3.0, 0.2), Line(5.0)])
    with pytest.raises(AssertionError, match="curvature step"):
        check_integrals(*step.sample(0.1), max_sharpness=0.3)
    smooth = turn(Pose(0.0, 0.0, 0.0), 1.0, 6.0, 0.2, 0.3)
    s, x, y, theta, kappa = smooth.sample(0.1)
    check_integrals(s, x, y, theta, kappa, 0.3)
    with pytest.raises(AssertionError, match="heading"):
        check_integrals(s, x, y, theta * 1.01, kappa, 0.3)
    with pytest.raises(AssertionError, match="position"):
        check_integrals(s, x * 1.001, y, theta, kappa, 0.3)


def test_drt_route_of_the_issue_has_no_curvature_step():
    """The issue's reproducer: turns at s ~ 473 m and 480 m were bare arcs (xc at its floor)."""
    network = load_network(sumo_example_networks() / "DRT/osm.net.xml")
    p = plan(network, "-142575690#0", "-142575690#3")
    s, x, y, theta, kappa = p.path.sample(0.05)
    assert np.max(np.abs(np.diff(kappa)) / np.diff(s)) <= p.params.max_sharpness * (1 + 1e-6)
    check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)


@pytest.fixture(scope="module")
def spider(tmp_path_factory):
    return load_network(build_spider(tmp_path_factory.mktemp("spider"), 6, 3))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), kappa_max=st.floats(0.12, 0.4), max_sharpness=st.floats(0.05, 1.0),
       turn_xc=st.floats(3.0, 9.0))
def test_sharpness_holds_over_a_sweep_of_routes_and_params(spider, seed, kappa_max, max_sharpness, turn_xc):
    params = PlannerParams(kappa_max=kappa_max, max_sharpness=max_sharpness, turn_xc=turn_xc)
    names = sorted(r for r in spider.roads if drivable_lanes(spider, r))
    origin, destination = random.Random(seed).sample(names, 2)
    try:
        p = plan(spider, origin, destination, params)
    except NoRouteError:
        return
    except PlanningError as exc:
        assert "road" in str(exc) or "junction" in str(exc)
        return
    assert max(abs(q.sigma) for q in p.path.primitives) <= max_sharpness * (1 + 1e-6)
    check_plan(spider, p, heading_tol=0.05, on_lane_tol=0.05)

"""Clothoid trigonometry, the half-turn solver, primitives and Path (examples and bad input)."""

import math

import numpy as np
import pytest

from sumo_crossroads.errors import GeometryError
from sumo_crossroads.geometry import (
    Arc, Clothoid, Line, Path, Pose, cosc, dcosc, dsinc, lane_change, sinc, solve_half_turn, turn,
)


def test_worked_example_of_section_4():
    half = solve_half_turn(math.pi / 4, 5.0, 0.2)
    assert half.alpha == pytest.approx(0.3945273011, abs=1e-9)
    assert half.delta_c == pytest.approx(0.3908708623, abs=1e-9)
    assert half.sigma == pytest.approx(0.0511677946, abs=1e-9)
    assert half.clothoid_length == pytest.approx(3.9087086229, abs=1e-9)
    assert half.arc_length == pytest.approx(1.9726365055, abs=1e-9)
    path = turn(Pose(0.0, 0.0, 0.0), math.pi / 2, 5.0, 0.2)
    x, y, theta, kappa = path.evaluate(half.length)
    assert (x, y) == pytest.approx((5.4799774730, 1.5910903388), abs=1e-9)
    assert theta == pytest.approx(math.pi / 4, abs=1e-12)
    assert path.length == pytest.approx(11.7626902568, abs=1e-9)
    end = path.end_pose
    assert math.hypot(end.x, end.y) == pytest.approx(10.0, abs=1e-9)
    corner = 5.0 / math.cos(math.pi / 4)
    assert (end.x, end.y) == pytest.approx((corner, corner), abs=1e-9)
    assert corner == pytest.approx(7.0710678, abs=1e-7)


def test_lane_change_example_of_section_4():
    path = lane_change(Pose(0.0, 0.0, 0.0), 3.0, 15.0, 0.2)
    assert len(path.primitives) == 4  # no arc
    assert math.atan(3 / 15) == pytest.approx(0.1973956, abs=1e-7)
    peak = max(abs(p.kappa_end) for p in path.primitives)
    assert peak == pytest.approx(0.102, abs=5e-4)
    end = path.end_pose
    assert (end.x, end.y, end.theta) == pytest.approx((15.0, 3.0, 0.0), abs=1e-12)


def test_cosc_sinc_at_zero_and_symmetry():
    assert cosc(0.0) == 1.0 and sinc(0.0) == 0.0
    d = np.linspace(-1.5, 1.5, 301)
    assert np.array_equal(cosc(d), cosc(-d))
    assert np.array_equal(sinc(d), -sinc(-d))
    assert np.all(sinc(d[d > 0]) < 0)
    assert dcosc(0.0) == 0.0 and dsinc(0.0) == pytest.approx(-2.0 / 3.0, abs=1e-15)  # sinc ~ -2 delta / 3


def test_half_turn_rejects_infeasible_requests_with_the_numbers():
    with pytest.raises(GeometryError, match=r"sin\(delta\)/kappa_max"):
        solve_half_turn(math.pi / 4, 3.0, 0.2)
    with pytest.raises(GeometryError, match="pure arc|must exceed"):  # at the limit: a pure arc
        solve_half_turn(0.6, math.sin(0.6) / 0.2, 0.2)
    half = solve_half_turn(0.6, math.sin(0.6) / 0.2 * (1 + 1e-9), 0.2)  # just above: tiny clothoids
    assert 0.0 < half.delta_c < 1e-6 and half.alpha + half.delta_c == pytest.approx(0.6, abs=1e-15)
    for bad in [(0.0, 5.0, 0.2), (-0.1, 5.0, 0.2), (math.pi / 2, 5.0, 0.2), (0.5, 0.0, 0.2), (0.5, 5.0, -1.0),
                (0.5, math.nan, 0.2), (0.5, 5.0, math.inf)]:
        with pytest.raises(GeometryError):
            solve_half_turn(*bad)
    assert issubclass(GeometryError, ValueError)


def test_turn_and_lane_change_reject_bad_input():
    pose = Pose(0.0, 0.0, 0.0)
    with pytest.raises(GeometryError, match="xc > sin"):
        turn(pose, math.pi / 2, 3.0, 0.2)
    for deflection in (0.0, math.pi, -math.pi, 4.0, math.nan):
        with pytest.raises(GeometryError, match="deflection"):
            turn(pose, deflection, 5.0, 0.2)
    with pytest.raises(GeometryError, match="kappa_max >"):
        lane_change(pose, 3.0, 5.0, 0.2)
    with pytest.raises(GeometryError):
        lane_change(pose, 3.0, -15.0, 0.2)
    with pytest.raises(GeometryError):
        turn((0, 0, 0), 1.0, 5.0, 0.2)


def test_primitives_validate():
    for bad in (lambda: Line(0.0), lambda: Line(-1.0), lambda: Arc(1.0, math.nan), lambda: Clothoid(math.inf, 0, 1),
                lambda: Pose(0.0, math.nan, 0.0), lambda: Path(Pose(0, 0, 0), [])):
        with pytest.raises(GeometryError):
            bad()


def test_concat_checks_continuity():
    a = Path.line(Pose(0.0, 0.0, 0.0), 10.0)
    b = turn(a.end_pose, 1.0, 5.0, 0.2)
    ab = a + b
    assert ab.length == pytest.approx(a.length + b.length)
    assert len(ab.primitives) == len(a.primitives) + len(b.primitives)
    assert ab.end_pose.theta == pytest.approx(1.0, abs=1e-12)
    a.concat(Path.line(Pose(10.0, 1e-10, 2 * math.pi + 1e-10), 1.0))  # within tolerance, heading mod 2 pi
    with pytest.raises(GeometryError, match="do not join"):
        a + Path.line(Pose(10.0, 1e-6, 0.0), 1.0)
    with pytest.raises(GeometryError, match="do not join"):
        a + Path.line(Pose(10.0, 0.0, 1e-6), 1.0)


def test_evaluate_extrapolates_along_the_end_tangents():
    path = turn(Pose(1.0, 2.0, 0.5), 1.2, 5.0, 0.2)
    x, y, theta, kappa = path.evaluate(np.array([-2.0, path.length + 3.0]))
    assert (x[0], y[0]) == pytest.approx((1.0 - 2.0 * math.cos(0.5), 2.0 - 2.0 * math.sin(0.5)), abs=1e-12)
    end = path.end_pose
    assert (x[1], y[1]) == pytest.approx((end.x + 3 * math.cos(end.theta), end.y + 3 * math.sin(end.theta)), abs=1e-12)
    assert list(kappa) == [0.0, 0.0] and theta[0] == 0.5


def test_scalar_small_and_large_evaluations_agree():
    path = lane_change(Pose(3.0, -1.0, 2.0), -3.0, 15.0, 0.2)
    s = np.linspace(-1.0, path.length + 1.0, 400)
    big = np.array(path.evaluate(s))
    small = np.array([path.evaluate(s[i:i + 5]) for i in range(0, 400, 5)]).transpose(1, 0, 2).reshape(4, -1)
    one = np.array([path.evaluate(float(v)) for v in s]).T
    assert np.abs(big - small).max() < 1e-12 and np.abs(big - one).max() < 1e-12


def test_sample_spacing_and_end():
    path = turn(Pose(0.0, 0.0, 0.0), -2.0, 6.0, 0.25)
    s, x, y, theta, kappa = path.sample(0.1)
    assert s[0] == 0.0 and s[-1] == path.length
    assert np.all(np.diff(s) <= 0.1 + 1e-12) and np.all(np.diff(s) > 0)
    assert (x[-1], y[-1], theta[-1]) == pytest.approx((path.end_pose.x, path.end_pose.y, path.end_pose.theta), abs=1e-12)
    with pytest.raises(GeometryError):
        path.sample(0.0)


def test_project_shapes():
    path = turn(Pose(0.0, 0.0, 0.0), math.pi / 2, 5.0, 0.2)
    s, d = path.project((0.0, 1.0))
    assert isinstance(s, float) and isinstance(d, float)
    assert (s, d) == pytest.approx((0.0, 1.0), abs=1e-12)
    s, d = path.project(np.array([[-1.0, -0.5], [2.0, 0.0]]))
    assert s.shape == (2,) and s[0] == pytest.approx(-1.0, abs=1e-12) and d[0] == pytest.approx(-0.5, abs=1e-12)
    with pytest.raises(GeometryError):
        path.project(np.zeros((3, 3)))
    with pytest.raises(GeometryError):
        path.project((math.nan, 0.0), 1.0)
    with pytest.raises(GeometryError):
        path.evaluate(math.nan)
    with pytest.raises(GeometryError):
        path.evaluate(np.array([0.0, math.inf]))


def test_clothoid_only_turn_has_no_arc():
    path = turn(Pose(0.0, 0.0, 0.0), math.pi / 4, 10.0, 0.2)
    assert [type(p) for p in path.primitives] == [Clothoid, Clothoid]
    assert max(abs(p.kappa_end) for p in path.primitives) < 0.2

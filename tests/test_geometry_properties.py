"""Hypothesis properties of turns, lane changes and general primitive chains."""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from sumo_crossroads.geometry import Arc, Clothoid, Line, Path, Pose, lane_change, turn

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(32)

poses = st.builds(
    Pose,
    st.floats(-1000.0, 1000.0),
    st.floats(-1000.0, 1000.0),
    st.floats(-math.pi, math.pi),
)


@st.composite
def turns(draw):
    """(pose, deflection, xc, kappa_max) of a feasible turn: xc above sin(|deflection|/2)/kappa_max."""
    pose = draw(poses)
    deflection = draw(st.floats(1e-3, math.pi - 1e-2)) * draw(st.sampled_from([1.0, -1.0]))
    kappa_max = draw(st.floats(0.02, 1.0))
    margin = draw(st.one_of(st.floats(1e-6, 1e-2), st.floats(1e-2, 30.0)))
    xc = math.sin(abs(deflection) / 2) / kappa_max * (1.0 + margin)
    return pose, deflection, xc, kappa_max


@st.composite
def lane_changes(draw):
    """(pose, lateral_offset, length, kappa_max) of a feasible lane change."""
    pose = draw(poses)
    offset = draw(st.floats(0.01, 20.0)) * draw(st.sampled_from([1.0, -1.0]))
    length = draw(st.floats(1.0, 100.0))
    needed = 4 * abs(offset) / (length**2 + offset**2)
    kappa_max = needed * (1.0 + draw(st.one_of(st.floats(1e-6, 1e-2), st.floats(1e-2, 50.0))))
    return pose, offset, length, kappa_max


primitives = st.one_of(
    st.builds(Line, st.floats(0.01, 200.0)),
    st.builds(Arc, st.floats(0.01, 50.0), st.floats(-0.5, 0.5)),
    st.builds(Clothoid, st.floats(0.01, 100.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
    # long and gentle, prone to cancellation in Fresnel differences
    st.builds(Clothoid, st.floats(50.0, 1000.0), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)),
    st.builds(lambda n, k, dk: Clothoid(n, k, k + dk), st.floats(10.0, 500.0), st.floats(-0.3, 0.3),
              st.floats(-1e-6, 1e-6)),
)
chains = st.builds(Path, poses, st.lists(primitives, min_size=1, max_size=5))


def _turn_target(pose, deflection, xc):
    corner = xc / math.cos(deflection / 2)  # distance from either end to the corner
    cx = pose.x + corner * math.cos(pose.theta)
    cy = pose.y + corner * math.sin(pose.theta)
    theta = pose.theta + deflection
    return cx + corner * math.cos(theta), cy + corner * math.sin(theta), theta


def _lane_change_target(pose, offset, length):
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return pose.x + length * c - offset * s, pose.y + length * s + offset * c, pose.theta


def _quadrature_positions(path):
    """x, y at every breakpoint by Gauss-Legendre quadrature of (cos theta, sin theta), theta from
    the path's heading (the integral of its curvature), independent of the closed-form positions."""
    bp = path.breakpoints
    x, y = [path.start_pose.x], [path.start_pose.y]
    for prim, a, b in zip(path.primitives, bp[:-1], bp[1:]):
        turning = max(abs(prim.kappa_start), abs(prim.kappa_end)) * (b - a)
        pieces = int(math.ceil(max((b - a) / 20.0, turning / 0.5, 1.0)))
        edges = np.linspace(a, b, pieces + 1)
        half = 0.5 * np.diff(edges)[:, None]
        s = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half * _NODES[None, :]
        theta = path.evaluate(s.ravel())[2].reshape(s.shape)
        x.append(x[-1] + float(np.sum(half * _WEIGHTS * np.cos(theta))))
        y.append(y[-1] + float(np.sum(half * _WEIGHTS * np.sin(theta))))
    return bp, np.array(x), np.array(y)


def _check_closed_form_against_quadrature(path, tol=1e-9):
    bp, xq, yq = _quadrature_positions(path)
    x, y, _, _ = path.evaluate(bp)
    assert np.abs(x - xq).max() <= tol and np.abs(y - yq).max() <= tol, (np.abs(x - xq).max(), np.abs(y - yq).max())


def _check_heading_is_integral_of_curvature(path):
    bp = path.breakpoints
    integral = 0.0
    for a, b in zip(bp[:-1], bp[1:]):
        # within a primitive kappa is linear in s, so the trapezoid rule is exact; the last node is
        # the left limit at the joint
        s = np.linspace(a, b, 20)
        s[-1] = np.nextafter(b, -np.inf) if b > a else b
        _, _, theta, kappa = path.evaluate(s)
        assert abs(theta[0] - path.start_pose.theta - integral) <= 1e-10
        inner = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
        assert np.abs(theta - theta[0] - inner).max() <= 1e-10
        integral += inner[-1] + kappa[-1] * (b - s[-1])
    assert abs(path.end_pose.theta - path.start_pose.theta - integral) <= 1e-10


def _check_g2_and_bounds(path, kappa_max):
    prims = path.primitives
    for a, b in zip(prims[:-1], prims[1:]):
        assert abs(a.kappa_end - b.kappa_start) <= 1e-12
    inner = path.breakpoints[1:-1]
    before = np.nextafter(inner, -np.inf)
    _, _, _, k_right = path.evaluate(inner)
    _, _, _, k_left = path.evaluate(before)
    slope = np.abs([p.sigma for p in prims[:-1]])  # the change of kappa over one ulp of s
    assert np.all(np.abs(k_right - k_left) <= 1e-12 + slope * (inner - before) * 2)
    _, _, _, k_ends = path.evaluate(np.array([0.0, path.length]))
    assert np.all(np.abs(k_ends) <= 1e-12) and prims[0].kappa_start == 0.0 and prims[-1].kappa_end == 0.0
    _, _, _, kappa, = path.sample(path.length / 500)[1:]
    assert np.abs(kappa).max() <= kappa_max * (1 + 1e-12)
    assert max(max(abs(p.kappa_start), abs(p.kappa_end)) for p in prims) <= kappa_max * (1 + 1e-12)


def _check_end_pose(path, target):
    end = path.end_pose
    assert math.hypot(end.x - target[0], end.y - target[1]) <= 1e-9
    assert abs(end.theta - target[2]) <= 1e-12
    x, y, theta, _ = path.evaluate(path.length)
    assert math.hypot(x - target[0], y - target[1]) <= 1e-9 and abs(theta - target[2]) <= 1e-12


def _local(path, s):
    """x, y, theta, kappa at s in the frame of the path's start pose."""
    x, y, theta, kappa = path.evaluate(s)
    p = path.start_pose
    c, sn = math.cos(p.theta), math.sin(p.theta)
    dx, dy = x - p.x, y - p.y
    return c * dx + sn * dy, -sn * dx + c * dy, theta - p.theta, kappa


@given(turns())
def test_turn_end_pose_is_the_closed_form_target(case):
    pose, deflection, xc, kappa_max = case
    _check_end_pose(turn(pose, deflection, xc, kappa_max), _turn_target(pose, deflection, xc))


@given(lane_changes())
def test_lane_change_end_pose_is_the_closed_form_target(case):
    pose, offset, length, kappa_max = case
    _check_end_pose(lane_change(pose, offset, length, kappa_max), _lane_change_target(pose, offset, length))


@given(st.one_of(turns().map(lambda c: (turn(*c), c[3])), lane_changes().map(lambda c: (lane_change(*c), c[3]))))
def test_maneuvers_are_g2_with_bounded_curvature_and_zero_at_the_ends(case):
    path, kappa_max = case
    _check_g2_and_bounds(path, kappa_max)


@given(st.one_of(turns().map(lambda c: turn(*c)), lane_changes().map(lambda c: lane_change(*c)), chains))
def test_heading_is_the_integral_of_curvature(path):
    _check_heading_is_integral_of_curvature(path)


@given(st.one_of(turns().map(lambda c: turn(*c)), lane_changes().map(lambda c: lane_change(*c)), chains))
def test_positions_equal_quadrature_of_the_heading(path):
    _check_closed_form_against_quadrature(path)


@given(turns(), st.floats(0.0, 1.0))
def test_right_turn_mirrors_left_turn(case, fraction):
    pose, deflection, xc, kappa_max = case
    left, right = turn(pose, abs(deflection), xc, kappa_max), turn(pose, -abs(deflection), xc, kappa_max)
    assert left.length == right.length
    s = np.linspace(0.0, left.length, 50)
    s[0] = fraction * left.length
    xl, yl, tl, kl = _local(left, s)
    xr, yr, tr, kr = _local(right, s)
    scale = max(1.0, left.length)
    assert np.abs(xl - xr).max() <= 1e-12 * scale and np.abs(yl + yr).max() <= 1e-12 * scale
    assert np.abs(tl + tr).max() <= 1e-12 and np.abs(kl + kr).max() <= 1e-15


@given(lane_changes())
def test_lane_change_mirrors(case):
    pose, offset, length, kappa_max = case
    left = lane_change(pose, abs(offset), length, kappa_max)
    right = lane_change(pose, -abs(offset), length, kappa_max)
    s = np.linspace(0.0, left.length, 50)
    xl, yl, tl, kl = _local(left, s)
    xr, yr, tr, kr = _local(right, s)
    assert np.abs(xl - xr).max() <= 1e-12 * left.length and np.abs(yl + yr).max() <= 1e-12 * left.length
    assert np.abs(tl + tr).max() <= 1e-12 and np.abs(kl + kr).max() <= 1e-15


def _points_at(path, s, offset):
    x, y, theta, _ = path.evaluate(s)
    return np.stack([x - offset * np.sin(theta), y + offset * np.cos(theta)], axis=-1)


@given(
    st.one_of(turns().map(lambda c: turn(*c)), lane_changes().map(lambda c: lane_change(*c)), chains),
    st.lists(st.tuples(st.floats(-0.1, 1.1), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0)), min_size=1, max_size=8),
)
def test_project_returns_points_placed_at_known_s_and_offset(path, placements):
    kappa_abs = max(max(abs(p.kappa_start), abs(p.kappa_end)) for p in path.primitives)
    radius = 1.0 / kappa_abs if kappa_abs > 0 else math.inf
    f, o, h = (np.array(v) for v in zip(*placements))
    s = f * path.length
    offset = o * min(2.0, radius)  # well inside the radius of curvature
    points = _points_at(path, s, offset)
    # with a hint near the previous position (as the controller calls it): the point comes back
    hint = s + h * min(1.0, 0.2 * path.length)
    for i in range(len(s)):
        si, di = path.project(points[i], float(hint[i]))
        assert abs(si - s[i]) <= 1e-9 and abs(di - offset[i]) <= 1e-9, (si, s[i], di, offset[i])
    sv, dv = path.project(points, hint)
    assert np.abs(sv - s).max() <= 1e-9 and np.abs(dv - offset).max() <= 1e-9
    # without a hint: a foot point at least as near as the one the point was placed from (unless the
    # path winds over itself, where foot points on different turns are within rounding of each other)
    if sum(max(abs(p.kappa_start), abs(p.kappa_end)) * p.length for p in path.primitives) > 2 * math.pi:
        return
    sg, dg = path.project(points)
    assert np.all(np.abs(dg) <= np.abs(offset) + 1e-9)
    assert np.abs(_points_at(path, sg, dg) - points).max() <= 1e-9


_coords = st.floats(-50.0, 50.0, allow_nan=False)


@given(st.lists(st.tuples(_coords, _coords), min_size=2, max_size=8), st.tuples(_coords, _coords))
def test_nearest_point_agrees_with_a_dense_sampling_of_the_polyline(vertices, point):
    """polyline.nearest_point against the nearest of 2000 points per segment: the same distance
    (to the sampling's resolution), and the point it names lies on the polyline at it."""
    from sumo_crossroads.geometry.polyline import nearest_point, project_to_polyline

    shape, p = np.array(vertices, float), np.array(point, float)
    d, foot = nearest_point(shape, p)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    samples = np.vstack([a + t * (b - a) for a, b in zip(shape[:-1], shape[1:])])
    brute = float(np.hypot(*(samples - p).T).min())
    step = max(float(np.hypot(*(b - a)) / 2000.0) for a, b in zip(shape[:-1], shape[1:]))
    assert brute - step - 1e-9 <= d <= brute + 1e-6  # (segments under a micrometre: to within one)
    assert math.isclose(float(np.hypot(*(foot - p))), d, abs_tol=1e-9)
    assert float(project_to_polyline(foot[None, :], shape)[0][0]) < 1e-6


@given(st.floats(0.0, 30.0), st.floats(0.1, 5.0), st.floats(0.0, 40.0), st.floats(0.0, 20.0))
def test_a_foes_reach_is_a_rollout_of_its_accel_up_to_its_top_speed(v, accel, v_top, horizon):
    """safety.reach_m (how far a foe can drive within the ego's horizon) against a 1 ms rollout
    of the same driver: accelerate at `accel` while below v_top, never slower than it started."""
    from sumo_crossroads.sim.safety import reach_m

    dt, x, speed = 0.001, 0.0, v
    for _ in range(int(round(horizon / dt))):
        nxt = min(speed + accel * dt, max(v_top, v))
        x += 0.5 * (speed + nxt) * dt
        speed = nxt
    x += speed * (horizon - round(horizon / dt) * dt)
    assert math.isclose(reach_m(v, accel, v_top, horizon), x, rel_tol=1e-3, abs_tol=1e-2)


@given(st.floats(5.0, 95.0), st.floats(0.55, math.pi - 0.55), st.floats(0.1, 3.0), st.floats(0.0, 2.0),
       st.lists(st.floats(0.01, 0.99), max_size=5), poses)
def test_where_a_band_about_a_crossing_line_is_first_and_last_met_is_its_edges(c, angle, half, margin, cuts, pose):
    """safety._first_crossing_m and _last_crossing_m (where the ego's front first comes into a
    crossing foe's way, and where it has left it) on a straight 100 m line cut into segments at
    `cuts`, crossed at `c` m by a line at `angle`, moved to `pose`: the edges of the band `half`
    wide either side of the crossing line, c -/+ half / sin(angle), widened by `margin` (the
    first no less than 0), as plane geometry gives them."""
    from sumo_crossroads.sim.safety import _first_crossing_m, _last_crossing_m

    def placed(points):
        rot = np.array([[math.cos(pose.theta), -math.sin(pose.theta)], [math.sin(pose.theta), math.cos(pose.theta)]])
        return np.asarray(points) @ rot.T + [pose.x, pose.y]

    line = placed([[0.0, 0.0]] + [[100.0 * t, 0.0] for t in sorted(cuts)] + [[100.0, 0.0]])
    d = np.array([math.cos(angle), math.sin(angle)])
    other = placed([np.array([c, 0.0]) - 30.0 * d, np.array([c, 0.0]) + 30.0 * d])
    across = half / math.sin(angle)
    assert math.isclose(_first_crossing_m(line, [other], half, margin), max(c - across - margin, 0.0), abs_tol=1e-6)
    assert math.isclose(_last_crossing_m(line, [other], half, margin), c + across + margin, abs_tol=1e-6)
    assert _first_crossing_m(line, [placed([[0.0, 5.0], [100.0, 5.0]])], half, margin) == -1.0

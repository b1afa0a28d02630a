"""Cross-check of the closed forms against an independent implementation: mpmath quadrature at
25 digits of the clothoid integral int_0^L exp(i (kappa0 u + sigma u^2 / 2)) du."""

import math

import mpmath
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sumo_crossroads.geometry import Clothoid, Path, Pose, cosc, dcosc, dsinc, sinc, solve_half_turn

mpmath.mp.dps = 25


def _reference_end(length, kappa0, kappa1):
    """End point of a clothoid from the origin at heading 0, by mpmath quadrature, the interval cut
    into pieces that each turn less than 1 rad."""
    sigma = (mpmath.mpf(kappa1) - kappa0) / length
    turning = max(abs(kappa0), abs(kappa1)) * length
    pieces = max(1, int(math.ceil(turning / 1.0)), int(math.ceil(length / 100.0)))
    edges = mpmath.linspace(0, mpmath.mpf(length), pieces + 1)
    z = mpmath.quad(lambda u: mpmath.expj(kappa0 * u + sigma * u * u / 2), edges)
    return float(z.real), float(z.imag)


def _end(length, kappa0, kappa1):
    end = Path(Pose(0.0, 0.0, 0.0), [Clothoid(length, kappa0, kappa1)]).end_pose
    return end.x, end.y


@pytest.mark.parametrize(
    "length, kappa0, kappa1",
    [
        (3.9087086229143018, 0.0, 0.2),  # the worked example's clothoids
        (3.9087086229143018, 0.2, 0.0),
        (500.0, 0.01, 0.011),  # long and gentle: Fresnel differences at t ~ 6 and 6.6 would cancel
        (1000.0, 0.2, 0.2 + 1e-9),  # almost an arc, sharpness 1e-12: shifted Fresnel argument ~ 1e5
        (2000.0, 0.05, 0.0501),
        (300.0, 1e-4, -1e-4),  # nearly straight through an inflection point (series)
        (800.0, 1e-4, -1e-4),
        (100.0, -0.3, 0.3),  # through an inflection point
        (50.0, 0.3, -0.1),
        (1e-6, 0.0, 2.0),  # extremely sharp, from a turn at the feasibility limit
        (10.0, -0.5, -0.4999999),
        (200.0, 0.0, 1e-6),
        (60.0, -0.2, 0.0),
    ],
)
def test_clothoid_end_points_match_quadrature(length, kappa0, kappa1):
    x, y = _end(length, kappa0, kappa1)
    xr, yr = _reference_end(length, kappa0, kappa1)
    assert math.hypot(x - xr, y - yr) <= 1e-9


@settings(max_examples=min(settings().max_examples, 60))
@given(st.one_of(
    st.tuples(st.floats(0.01, 50.0), st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)),
    st.tuples(st.floats(100.0, 2000.0), st.floats(-0.01, 0.01), st.floats(-0.01, 0.01)),  # long, gentle
))
def test_random_clothoid_end_points_match_quadrature(case):
    length, kappa0, kappa1 = case
    x, y = _end(length, kappa0, kappa1)
    xr, yr = _reference_end(length, kappa0, kappa1)
    assert math.hypot(x - xr, y - yr) <= 1e-9


@settings(max_examples=min(settings().max_examples, 80))
@given(st.one_of(st.floats(-1.5, 1.5), st.sampled_from([1e-12, -1e-6, 0.01, 0.4999999, 0.5, 0.5000001, 1.5])))
def test_cosc_sinc_and_derivatives_match_quadrature(delta):
    d = mpmath.mpf(delta)
    c = mpmath.quad(lambda u: mpmath.cos(d * (1 - u * u)), [0, 1])
    s = -mpmath.quad(lambda u: mpmath.sin(d * (1 - u * u)), [0, 1])
    dc = -mpmath.quad(lambda u: (1 - u * u) * mpmath.sin(d * (1 - u * u)), [0, 1])
    ds = -mpmath.quad(lambda u: (1 - u * u) * mpmath.cos(d * (1 - u * u)), [0, 1])
    assert abs(cosc(delta) - float(c)) <= 1e-15 and abs(sinc(delta) - float(s)) <= 1e-15
    assert abs(dcosc(delta) - float(dc)) <= 1e-14 and abs(dsinc(delta) - float(ds)) <= 1e-14


@settings(max_examples=min(settings().max_examples, 60))
@given(st.floats(1e-3, math.pi / 2 - 1e-3), st.floats(0.05, 1.0), st.floats(1e-4, 20.0))
def test_half_turn_chord_projects_to_xc(delta, kappa_max, margin):
    """The half-turn (clothoid, then arc) integrated by mpmath ends on the symmetry tangent at
    heading delta, with its chord projecting to xc there (the definition of xc)."""
    xc = math.sin(delta) / kappa_max * (1 + margin)
    half = solve_half_turn(delta, xc, kappa_max)
    sigma = mpmath.mpf(half.sigma)
    lc, la, k = mpmath.mpf(half.clothoid_length), mpmath.mpf(half.arc_length), mpmath.mpf(half.kappa_peak)
    z = mpmath.quad(lambda u: mpmath.expj(sigma * u * u / 2), [0, lc / 2, lc])
    theta_c = k * lc / 2
    if la > 0:
        z += mpmath.quad(lambda u: mpmath.expj(theta_c + k * u), [0, la / 2, la])
    assert abs(float(theta_c + k * la) - delta) <= 1e-12
    chord_along = float(z.real * mpmath.cos(delta) + z.imag * mpmath.sin(delta))
    assert abs(chord_along - xc) <= 1e-9 * max(1.0, xc)
    assert half.kappa_peak <= kappa_max * (1 + 1e-12)

"""The lane track's assignment of path samples to the route's lanes: the banded dynamic
programme against a brute-force one, and the pruned distances against all of them."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, strategies as st

from sumo_crossroads.network import load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim import lanes_along
from sumo_crossroads.sim.lanes_along import _distances, _monotone_assignment, plan_lane_track

from netbuild import plain_network


def _brute_force(dist: np.ndarray) -> tuple[float, list[int]]:
    """The least summed distance over every non-decreasing assignment starting on segment 0
    (exhaustive: small matrices only), and one assignment that reaches it."""
    k_count, n = dist.shape
    best = (math.inf, [])

    def walk(j, k, total, seq):
        nonlocal best
        if total >= best[0]:
            return
        if j == n:
            best = (total, seq)
            return
        for k2 in range(k, k_count):
            walk(j + 1, k2, total + dist[k2, j], seq + [k2])

    walk(1, 0, dist[0, 0], [0])
    return best


def _total(dist, assign):
    return sum(dist[k, j] for j, k in enumerate(assign))


@given(st.integers(1, 4), st.integers(1, 6), st.integers(0, 10_000))
def test_the_assignment_is_the_least_monotone_one(k_count, n, seed):
    rng = np.random.default_rng(seed)
    dist = rng.uniform(0.0, 10.0, (k_count, n)).round(1)  # rounded: ties too
    assign = _monotone_assignment(dist)
    least, _seq = _brute_force(dist)
    assert assign[0] == 0 and all(b >= a for a, b in zip(assign, assign[1:]))
    assert _total(dist, assign) == least or math.isclose(_total(dist, assign), least, rel_tol=1e-12)


@given(st.integers(0, 10_000))
def test_the_banded_programme_equals_the_dense_one_where_far_entries_are_dropped(seed):
    """Windows of a few segments along the samples (as along a route): entries outside them inf.
    The banded result has the least total over the windowed entries (brute force on them)."""
    rng = random.Random(seed)
    k_count, n = rng.randint(2, 5), rng.randint(2, 7)
    dist = np.full((k_count, n), math.inf)
    lo = 0
    for j in range(n):
        hi = min(k_count - 1, lo + rng.randint(0, 2))
        dist[lo:hi + 1, j] = [rng.uniform(0, 5) for _ in range(hi - lo + 1)]
        lo = min(k_count - 1, lo + rng.randint(0, 1))
    assign = _monotone_assignment(dist)
    least, _seq = _brute_force(dist)
    if not math.isfinite(least):
        assert assign is None
    else:
        assert math.isclose(_total(dist, assign), least, rel_tol=1e-12)


def test_no_near_segment_at_a_sample_asks_for_all_distances():
    dist = np.array([[1.0, math.inf], [math.inf, math.inf]])
    assert _monotone_assignment(dist) is None
    assert _monotone_assignment(np.array([[math.inf, 1.0], [1.0, 1.0]])) is None  # not on the first edge


def _tracks_equal(a, b):
    return (a.lane_ids == b.lane_ids and np.array_equal(a.s_start, b.s_start)
            and np.array_equal(a.sample_lane_pos, b.sample_lane_pos))


def test_pruned_distances_give_the_track_of_all_distances(tmp_path, monkeypatch):
    """On the Fig. 1 map and a 4 x 4 grid with two-lane roads, random routes: the track with
    distances computed only within NEAR_M of a segment equals the one with every distance."""
    fig1 = load_network()
    nodes = [(i, j) for i in range(4) for j in range(4)]
    pairs = [(a, b) for a in nodes for b in nodes if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1]
    grid = plain_network(
        tmp_path, "grid",
        "<nodes>" + "".join(f'<node id="n{i}{j}" x="{100 * i}" y="{100 * j}" type="priority"/>' for i, j in nodes)
        + "</nodes>",
        "<edges>" + "".join(f'<edge id="e{a[0]}{a[1]}{b[0]}{b[1]}" from="n{a[0]}{a[1]}" to="n{b[0]}{b[1]}" '
                            f'numLanes="2" speed="13.9"/>' for a, b in pairs) + "</edges>")
    checked = 0
    for network in (fig1, grid):
        roads = sorted(network.roads)
        rng = random.Random(5)
        for _ in range(12):
            try:
                p = plan(network, rng.choice(roads), rng.choice(roads))
            except Exception:
                continue
            pruned = plan_lane_track(p, network, 2.0)
            with monkeypatch.context() as m:
                m.setattr(lanes_along, "NEAR_M", math.inf)
                full = plan_lane_track(p, network, 2.0)
            assert _tracks_equal(pruned, full), p.edges
            checked += 1
    assert checked >= 12


def test_distances_beyond_near_are_not_computed():
    network = load_network()
    p = plan(network, "r11", "r15")
    x, y, _t, _k = p.path.evaluate(np.array([0.0, p.path.length]))
    points = np.column_stack([x, y])
    segments = [[network.net.getEdge(network.road(r).edge_id).getLanes()[0]] for r in ("r11", "r15")]
    dist, _best = _distances(segments, points, 25.0)
    full, _ = _distances(segments, points, math.inf)
    assert np.all(np.isfinite(full))
    near = full <= 25.0
    np.testing.assert_array_equal(dist[near], full[near])  # within reach: exact
    assert np.all(np.isinf(dist) | (dist == full))
    far = full > 100.0  # the other road's lanes, well beyond NEAR_M of their bounding boxes
    assert far.any() and np.all(np.isinf(dist[far]))


def test_lane_pos_stays_on_the_lane_of_its_run():
    """Between a run's last sample and the next run's first (on another lane, its positions from
    that lane's start) the front's lane position goes on along its own run's lane: on Fig. 1's
    r11 -> r15 (lane changes and junctions), at every run boundary, the position just before it
    continues the run's last step and the one at it is the next run's first sample's."""
    network = load_network()
    p = plan(network, "r11", "r15")
    track = plan_lane_track(p, network, 2.0)
    ss, pos = track.sample_s, track.sample_lane_pos
    assert len(track.s_start) > 4
    for start in track.s_start[1:]:
        j = int(np.searchsorted(ss, start))  # the next run's first sample
        assert ss[j] == start
        rate = (pos[j - 1] - pos[j - 2]) / (ss[j - 1] - ss[j - 2])
        s = 0.5 * (ss[j - 1] + ss[j])
        assert track.lane_pos(s) == pytest.approx(pos[j - 1] + rate * (s - ss[j - 1]), abs=1e-9)
        assert track.lane_pos(start) == pytest.approx(pos[j], abs=1e-9)
    for k in range(0, len(ss) - 1, 7):  # inside a run: linear between its samples
        if track.index_at(ss[k]) == track.index_at(ss[k + 1]):
            s = ss[k] + 0.25 * (ss[k + 1] - ss[k])
            assert track.lane_pos(s) == pytest.approx(pos[k] + 0.25 * (pos[k + 1] - pos[k]), abs=1e-9)

"""MpcDriver without SUMO: the ego's driver seam (start / step with a speed magnitude) drives a
three-point turn piece by piece, in reverse where the gear says so, standing still at each cusp."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_crossroads.control import VehicleParams
from sumo_crossroads.geometry import GearedPath
from sumo_crossroads.network import build_dead_end, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.driver import MpcDriver


@pytest.fixture(scope="module")
def k_turn(tmp_path_factory):
    net = load_network(build_dead_end(tmp_path_factory.mktemp("dead_end"), lanes=2))
    p = plan(net, "in", "out")
    assert isinstance(p.path, GearedPath)
    return p.path


@pytest.mark.parametrize("model", ["paper", "bicycle"])
def test_driver_drives_the_pieces_and_stops_at_each_cusp(k_turn, model):
    driver = MpcDriver(k_turn, model)
    state = driver.start()
    dt = driver.sampling_period_s
    log = []
    for _ in range(int(3 * k_turn.length / (3.0 * dt)) + 400):
        if state.s >= driver.length - 1e-9:
            break
        state = driver.step(state, 3.0, dt)
        log.append((state.s, state.x, state.y, state.theta, driver.speed_mps))
    s, x, y, theta, v = np.array(log).T
    assert s[-1] >= driver.length - 1e-9
    for s_c in k_turn.cusps:  # each cusp reached, with a step standing still there
        at = np.flatnonzero(np.isclose(s, s_c))
        assert at.size and np.any(v[at] == 0.0)
    gear = k_turn.gear_at(np.clip(s - 1e-9, 0.0, None))
    moving = v != 0.0
    assert np.all(np.sign(v[moving]) == gear[moving])
    px, py = k_turn.evaluate(np.minimum(s, k_turn.length))[:2]
    a = driver.axle_offset_m  # the rear axle follows a multi-point turn: D / 2 behind Eq. 8's point
    assert a == (0.0 if model == "bicycle" else pytest.approx(VehicleParams().wheelbase_m / 2))
    rx, ry = x - a * np.cos(theta), y - a * np.sin(theta)
    assert np.max(np.hypot(rx - px, ry - py)) <= 0.25  # along-track and lateral, from the driven progress
    assert np.max(np.abs(driver.lateral_offsets(x, y, theta, s))) <= 0.1
    assert driver.failed_solves == 0


def test_driver_reference_is_the_path_with_the_vehicles_heading(k_turn):
    driver = MpcDriver(k_turn, "bicycle")  # rear-axle reference: theta_ref is the path's heading
    s = np.linspace(0.0, k_turn.length, 2001)
    x_ref, y_ref, theta_ref, _, kappa_ref, _ = driver.reference_at(s)
    x, y, theta, kappa = k_turn.evaluate(s)
    assert np.max(np.hypot(x_ref - x, y_ref - y)) < 1e-3
    assert np.max(np.abs(np.remainder(theta_ref - theta + np.pi, 2 * np.pi) - np.pi)) < 1e-3
    assert np.max(np.abs(kappa_ref - kappa)) <= 0.3 * 0.05 + 1e-9

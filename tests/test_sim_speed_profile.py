"""The speed profile along the planned path: curvature, sharpness (steering rate), SUMO's lane
speed limits, braking and accelerating ahead, capped by the set speed; and `run --speed 14`
on the bundled Fig. 1 network keeping the lateral acceleration within --lateral-accel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sumo_crossroads.cli import main
from sumo_crossroads.control import ActuatorParams, VehicleParams, vehicle_model
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.lanes_along import plan_lane_track
from sumo_crossroads.sim.speed_profile import MAX_SPEED_MPS, lane_speeds_of, speed_profile

from test_cli_run import _exit_code, _one_error_line
from test_sim_scenario import PAPER_MAX_ERROR_M, distance_to_polyline, path_samples, read_trajectory

A_LAT = 2.0


@pytest.fixture(scope="module")
def fig1_plan():
    net = load_network(fig1_net_path())
    p = plan(net, "r11", "r15")
    return net, p


@pytest.mark.parametrize("model", ["paper", "bicycle"])
def test_profile_keeps_curvature_sharpness_and_braking_limits(fig1_plan, model):
    _net, p = fig1_plan
    accel, decel, set_speed = 1.5, 3.0, 20.0
    prof = speed_profile(p.path, set_speed, model=model, lateral_accel_mps2=A_LAT, accel_mps2=accel,
                         decel_mps2=decel)
    s, v = prof.s, prof.v
    assert v.max() <= set_speed + 1e-9 and v.min() > 0
    _s, _x, _y, _th, kappa = p.path.sample(np.diff(s).mean())
    kappa = np.interp(s, _s, kappa)
    assert np.all(v ** 2 * np.abs(kappa) <= A_LAT * (1 + 1e-6))
    phi = vehicle_model(model, VehicleParams()).steering(np.abs(kappa))
    rate = np.abs(np.diff(phi)) / np.diff(s) * np.minimum(v[1:], v[:-1])  # rad/s driving each interval
    assert rate.max() <= ActuatorParams().rate_limit_rad_s * 1.01
    ds = np.diff(s)
    assert np.all(v[:-1] ** 2 <= v[1:] ** 2 + 2 * decel * ds + 1e-9)  # it can brake into every cap
    assert np.all(v[1:] ** 2 <= v[:-1] ** 2 + 2 * accel * ds + 1e-9)
    assert v.max() >= 0.99 * set_speed  # the straights are fast
    assert prof.driving_time_s < p.path.length / 3.0  # faster than the paper's constant 3 m/s


def test_profile_keeps_lane_speed_limits_and_grows_with_the_lateral_budget(fig1_plan):
    net, p = fig1_plan
    track = plan_lane_track(p, net, VehicleParams().front_bumper_offset_m)
    limits = lane_speeds_of(net.net, track)
    assert limits and set(limits) <= set(track.lane_ids)
    prof = speed_profile(p.path, 60.0, lane_track=track, lane_speeds=limits)
    runs = np.searchsorted(track.s_start, prof.s, side="right") - 1
    lane_limit = np.array([limits[track.lane_ids[i]] for i in runs])
    assert np.all(prof.v <= lane_limit + 1e-9)
    soft = speed_profile(p.path, 60.0, lateral_accel_mps2=1.0)
    hard = speed_profile(p.path, 60.0, lateral_accel_mps2=4.0)
    assert np.all(soft.v <= hard.v + 1e-9) and np.any(soft.v < hard.v - 0.1)
    assert prof.cap(0.0, p.path.length) == pytest.approx(prof.v.min())


@pytest.mark.parametrize("speed", [0.0, -1.0, MAX_SPEED_MPS * 1.01, float("nan"), float("inf")])
def test_profile_refuses_a_set_speed_out_of_range(fig1_plan, speed):
    with pytest.raises(ValueError, match="speed"):
        speed_profile(fig1_plan[1].path, speed)


def test_run_at_14_mps_keeps_the_lateral_acceleration_and_tracks(tmp_path, capsys):
    out = tmp_path / "fast"
    assert main(["run", "r11", "r15", "--speed", "14", "--out", str(out), "--quiet", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    tr = read_trajectory(out / "trajectory.csv")
    dtheta = np.remainder(np.diff(tr["theta"]) + np.pi, 2 * np.pi) - np.pi
    lateral = np.abs(tr["v"][1:] * dtheta / np.diff(tr["t"]))  # v of the step times its yaw rate
    assert lateral.max() <= A_LAT * 1.05
    assert m["max_lateral_accel_mps2"] == pytest.approx(lateral.max(), rel=1e-3, abs=1e-3)
    assert tr["v"].max() > 10.0  # it did drive fast somewhere
    assert m["reached_destination"] and m["collisions_ego"] == 0
    p = plan(load_network(fig1_net_path()), "r11", "r15")
    dist = distance_to_polyline(*path_samples(p), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M
    assert 0 < m["max_steering_rate_rad_s"] <= ActuatorParams().rate_limit_rad_s


@pytest.mark.parametrize("speed", ["1e9", "0", "-3", "70.5", "nan"])
def test_run_refuses_a_speed_out_of_range_with_one_error_line(tmp_path, capsys, speed):
    out = tmp_path / "never"
    assert _exit_code(["run", "r11", "r15", f"--speed={speed}", "--out", str(out), "--quiet"]) == 2
    assert "speed" in _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("uniform", [True, False])
def test_cap_is_never_above_the_profile_over_the_stretch(fig1_plan, uniform):
    prof = speed_profile(fig1_plan[1].path, 14.0)
    if not uniform:  # the same speeds on a grid with uneven spacing
        from sumo_crossroads.sim.speed_profile import SpeedProfile

        s = prof.s + 0.1 * np.sin(np.arange(prof.s.size)) * (np.arange(prof.s.size) % 3 == 1)
        prof = SpeedProfile(s, prof.v)
    rng = np.random.default_rng(3)
    starts = np.r_[rng.uniform(-1.0, prof.s[-1] + 1.0, 500), prof.s[rng.integers(0, prof.s.size, 100)]]
    for a, r in zip(starts, np.r_[rng.uniform(0.0, 4.0, 500), rng.uniform(0.0, 0.3, 100)]):
        # the profile (linear between samples) over the stretch: its ends and the samples inside
        inside = prof.s[(prof.s > a) & (prof.s < a + r)]
        stretch = np.interp(np.r_[np.linspace(a, a + r, 64), inside], prof.s, prof.v)
        assert prof.cap(a, r) == pytest.approx(stretch.min(), abs=1e-12)


def test_following_the_cap_brakes_no_harder_than_the_profile(fig1_plan):
    """Driving at the cap step by step (0.05 s), the speed falls no faster than the profile's
    braking allows (its decel, 0.9 x 3 m/s^2, and a little for the step): taking the samples that
    bracket each step's stretch whole, it fell by a 0.25 m step of the profile at once at low
    speeds, up to 7.5 m/s^2."""
    prof = speed_profile(fig1_plan[1].path, 3.0)
    s, v, dt, worst = 0.0, prof.at(0.0), 0.05, 0.0
    while s < prof.s[-1] - 1.0:
        v_next = prof.cap(s, max(v, 0.5) * dt)
        worst = max(worst, (v - v_next) / dt)
        s, v = s + v_next * dt, v_next
    assert 0.5 < worst <= 0.9 * 3.0 * 1.1


def test_time_between_two_points_agrees_with_a_simulated_drive(fig1_plan):
    """SpeedProfile.time_s against an independent count: driving the profile's speed in 1 ms
    steps from s0 until s1 takes that long; it is additive and 0 backwards, and from start to end
    it is driving_time_s."""
    _net, p = fig1_plan
    prof = speed_profile(p.path, 3.0)
    rng = np.random.default_rng(5)
    for s0, s1 in np.sort(rng.uniform(0.0, float(prof.s[-1]), (6, 2)), axis=1):
        s, t, dt = float(s0), 0.0, 1e-3
        while s < s1:
            s += prof.at(s) * dt
            t += dt
        assert prof.time_s(s0, s1) == pytest.approx(t, rel=1e-3, abs=5e-3)
        mid = 0.5 * (s0 + s1)
        assert prof.time_s(s0, s1) == pytest.approx(prof.time_s(s0, mid) + prof.time_s(mid, s1))
        assert prof.time_s(s1, s0) == 0.0
    assert prof.time_s(0.0, float(prof.s[-1])) == pytest.approx(prof.driving_time_s)
    assert prof.time_s(0.0, float("inf")) == pytest.approx(prof.driving_time_s)  # clipped to the profile

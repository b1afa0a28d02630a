"""Guiding point <-> front bumper conversion, and SUMO placing the ego exactly where asked."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_sim_nets import build_crossroads, lane_path

from sumo_crossroads.sim.ego import EgoVehicle, PathFollower
from sumo_crossroads.control import VehicleParams
from sumo_crossroads.control.vehicle import front_offset_m, vehicle_model
from sumo_crossroads.sim.placement import front_bumper_scalar, from_front_bumper, sumo_angle, to_front_bumper, yaw
from sumo_crossroads.sim.sumo import FCD_FILE, close_sumo, start_sumo, sumo_command

coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)


@given(coord, coord, angle, st.floats(0.0, 10.0))
def test_front_bumper_round_trip(x, y, theta, offset):
    xf, yf, a = to_front_bumper(x, y, theta, offset)
    assert math.hypot(xf - x, yf - y) == pytest.approx(offset, abs=1e-9)
    x2, y2, th2 = from_front_bumper(xf, yf, a, offset)
    assert (x2, y2) == (pytest.approx(x, abs=1e-8), pytest.approx(y, abs=1e-8))
    assert math.remainder(th2 - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert -math.pi < th2 <= math.pi
    assert 0.0 <= a < 360.0
    assert np.allclose(front_bumper_scalar(x, y, theta, offset)[:2], (xf, yf))
    assert math.remainder(front_bumper_scalar(x, y, theta, offset)[2] - a, 360.0) == pytest.approx(0.0, abs=1e-9)


def test_sumo_angle_is_navigational():
    assert np.allclose(sumo_angle(np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])), [90.0, 0.0, 270.0, 180.0])
    assert np.allclose(yaw([90.0, 0.0, 270.0, 180.0]), [0.0, math.pi / 2, math.pi, -math.pi / 2])


def test_body_rejects_an_axle_outside_the_body():
    with pytest.raises(ValueError):
        VehicleParams(wheelbase_m=4.0, length_m=4.5, rear_overhang_m=0.9)
    assert VehicleParams().front_bumper_offset_m == pytest.approx(4.5 - 0.9)


@pytest.mark.parametrize("model_name", ["paper", "bicycle"])
@given(phi=st.floats(-0.25, 0.25), v=st.floats(0.5, 15.0), theta0=st.floats(-math.pi, math.pi))
def test_the_placed_body_rolls_on_its_rear_wheels(model_name, phi, v, theta0):
    """Whatever point a model steers, SUMO's body is placed so that its rear axle (front bumper
    minus the body's rear-axle offset) moves along the body's yaw: the rear wheels do not slip.
    Eq. 8 steers the point midway between the axles (it moves along theta + phi); placing the body
    as if that point were the rear axle made a car turning at kappa_max swing its front 1.9 m
    outside its path (1.0 m when placed right), over the next lane, where a junction's crossing
    traffic met it."""
    body = VehicleParams()
    model = vehicle_model(model_name, body)
    offset = front_offset_m(model, body)
    dt, n = 1e-3, 400
    x, y, theta = [0.0], [0.0], [theta0]
    for _ in range(n):  # Heun's method on the model at constant steering
        d1 = model.f_scalar(theta[-1], phi, v)
        d2 = model.f_scalar(theta[-1] + dt * d1[2], phi, v)
        x.append(x[-1] + 0.5 * dt * (d1[0] + d2[0]))
        y.append(y[-1] + 0.5 * dt * (d1[1] + d2[1]))
        theta.append(theta[-1] + 0.5 * dt * (d1[2] + d2[2]))
    x, y, theta = map(np.asarray, (x, y, theta))
    xf, yf, _angle = to_front_bumper(x, y, theta, offset)
    xr, yr = xf - body.front_bumper_offset_m * np.cos(theta), yf - body.front_bumper_offset_m * np.sin(theta)
    vx, vy = np.gradient(xr, dt), np.gradient(yr, dt)
    lateral = -vx * np.sin(theta) + vy * np.cos(theta)  # the rear axle's speed across the body
    assert np.abs(lateral[1:-1]).max() <= 1e-5 * v
    turning = model.curvature(phi) * v  # and SUMO's body turns at the model's own rate
    assert np.gradient(theta, dt)[1:-1] == pytest.approx(np.full(n - 1, turning), abs=1e-6)


def _fcd(path, veh_id):
    rows = []
    for ts in ET.parse(path).getroot().iter("timestep"):
        for v in ts.iter("vehicle"):
            if v.get("id") == veh_id:
                rows.append((float(ts.get("time")), float(v.get("x")), float(v.get("y")), float(v.get("angle"))))
    return np.array(rows)


def test_fcd_reports_the_requested_front_bumper_through_a_turn(tmp_path):
    net = build_crossroads(tmp_path, lanes=2)
    path = lane_path(net, ["WC", "CN"], lane_index=1, start_m=3.0, end_m=40.0)
    sim = start_sumo(sumo_command(net, tmp_path, fcd="ego"))
    try:
        body = VehicleParams()
        ego = EgoVehicle(sim, "ego", ["WC", "CN"], PathFollower(path), body=body)
        while True:
            sim.simulationStep()
            assert sim.vehicle.getLaneID("ego") if "ego" in sim.vehicle.getIDList() else True
            if not ego.step():
                break
    finally:
        close_sumo(sim)
    tr = ego.trajectory()
    fcd = _fcd(tmp_path / FCD_FILE, "ego")
    assert fcd[0, 0] < tr["t"][0]  # SUMO's own insertion step, before the first placement
    fcd = fcd[fcd[:, 0] >= tr["t"][0] - 1e-9]
    assert len(fcd) == len(tr["t"]) and np.allclose(fcd[:, 0], tr["t"])
    xf, yf, a = to_front_bumper(tr["x"], tr["y"], tr["theta"], body.front_bumper_offset_m)
    assert np.max(np.hypot(fcd[:, 1] - xf, fcd[:, 2] - yf)) < 0.01
    assert np.max(np.abs((fcd[:, 3] - a + 180.0) % 360.0 - 180.0)) < 0.01
    x, y, _ = from_front_bumper(fcd[:, 1], fcd[:, 2], fcd[:, 3], body.front_bumper_offset_m)
    assert np.max(np.hypot(x - tr["x"], y - tr["y"])) < 0.01
    end = path.length - body.front_bumper_offset_m  # it arrives with its front bumper at the path's end
    assert end - 1e-9 <= tr["s"][-1] < end + 0.2

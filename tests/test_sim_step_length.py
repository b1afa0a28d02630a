"""Any SUMO step length: the MPC driver runs k controller periods per SUMO step (at the period
nearest its own that divides the step), the ego is placed once per step; r11 -> r15 on the
bundled Fig. 1 network still tracks within the paper's 0.4 m. Real SUMO via libsumo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sumo_crossroads.control import VehicleParams
from sumo_crossroads.control.vehicle import front_offset_m, vehicle_model
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.driver import MpcDriver
from sumo_crossroads.sim.scenario import RunConfig, run_scenario

from test_sim_scenario import PAPER_MAX_ERROR_M, distance_to_polyline, path_samples, read_trajectory


@pytest.mark.parametrize("step", [1.0, 0.1, 0.07])
def test_r11_r15_at_any_step_length_tracks_within_the_papers_error(tmp_path, step):
    out = tmp_path / "run"
    result = run_scenario(RunConfig(out_dir=str(out), step_length_s=step, figures=False), progress=False)
    m = result.metrics
    assert m["reached_destination"] and m["collisions_ego"] == 0 and m["failed_solves"] == 0
    assert m["step_length_s"] == pytest.approx(step)
    k, period = m["controller_periods_per_step"], m["controller_period_s"]
    assert k >= 1 and k * period == pytest.approx(step)
    own = RunConfig().mpc.sampling_period_s
    for other in (k - 1, k + 1):  # no other whole number of periods comes nearer the MPC's own
        if other >= 1:
            assert abs(step / other - own) >= abs(period - own) - 1e-12
    tr = read_trajectory(out / "trajectory.csv")
    assert np.allclose(np.diff(tr["t"]), step)  # placed once per SUMO step
    dist = distance_to_polyline(*path_samples(result.plan), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M
    offset = front_offset_m(vehicle_model(RunConfig().model), VehicleParams())
    assert tr["s"][-1] >= result.plan.path.length - offset - 1e-6  # front bumper at the end


def test_one_long_step_is_the_same_as_its_periods():
    p = plan(load_network(fig1_net_path()), "r11", "r15")
    a, b = MpcDriver(p.path), MpcDriver(p.path)
    T = a.sampling_period_s
    sa, sb = a.start(), b.start()
    for _ in range(40):
        sa = a.step(sa, 3.0, 10 * T)
        for _ in range(10):
            sb = b.step(sb, 3.0, T)
    assert a.periods_per_step == 10 and b.periods_per_step == 1
    assert math.isclose(sa.x, sb.x, abs_tol=1e-9) and math.isclose(sa.y, sb.y, abs_tol=1e-9)
    assert math.isclose(sa.s, sb.s, abs_tol=1e-9)
    assert a.max_steering_rate_rad_s == pytest.approx(b.max_steering_rate_rad_s)
    assert a.max_steering_rate_rad_s > 0


def test_a_step_length_that_is_no_number_is_refused():
    with pytest.raises(ValueError, match="step length"):
        RunConfig(step_length_s=0.0)
    p = plan(load_network(fig1_net_path()), "r11", "r15")
    with pytest.raises(ValueError, match="step length"):
        MpcDriver(p.path).set_step_length(float("nan"))

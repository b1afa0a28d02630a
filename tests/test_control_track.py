"""Closed-loop tracking without SUMO: the paper's experiment (Figs. 11-14), convergence, bounds."""

import math

import numpy as np
import pytest

from sumo_crossroads.control import (MODELS, ActuatorParams, MpcController, MpcParams, VehicleParams,
                                     r11_r15_like_path, steering_limit, track)
from sumo_crossroads.control.plot import write_track_result_figures
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan


@pytest.fixture(scope="module")
def path():
    """The planner's r11 -> r15 path on the Fig. 1 network (the paper's Figs. 11-14)."""
    return plan(load_network(fig1_net_path()), "r11", "r15").path


@pytest.fixture(scope="module")
def runs(path):
    return {m: track(path, speed=3.0, model=m) for m in MODELS}


@pytest.mark.parametrize("name", MODELS)
def test_r11_r15_at_3_mps_within_0_4_m(runs, path, name):
    r = runs[name]
    assert r.reached_end and r.failed_solves == 0
    assert r.max_abs_error <= 0.4
    assert r.s[-1] > path.length - 0.2 and r.t.size * 0.05 == pytest.approx(path.length / 3.0, rel=0.01)


def test_papers_model_tracks_its_own_trajectory_reference(runs):
    """Under Eq. 8 the reference is a trajectory of the model (phi_ref lags the curvature over
    D / 2 m), so the only error left is the transient: r11 -> r15 within 5 cm (with the steady
    steering of each sample as the reference it was 0.13 m)."""
    assert runs["paper"].max_abs_error <= 0.05


@pytest.mark.parametrize("name", MODELS)
def test_bounds_hold_at_every_step(runs, name):
    r = runs[name]
    u_max = steering_limit(MpcController(r11_r15_like_path(), model=name).model, VehicleParams())
    assert np.all(np.abs(r.phi) <= u_max + 1e-9)
    assert np.all(np.abs(r.phi - r.phi_ref) <= MpcParams().du_max_rad + 1e-9)


@pytest.mark.parametrize("name", MODELS)
def test_half_metre_start_offset_converges(name):
    path = r11_r15_like_path()
    for offset in (0.5, -0.5):
        r = track(path, speed=3.0, model=name, initial_offset=offset)
        e = np.abs(r.lateral_error)
        assert e[0] == pytest.approx(0.5, abs=1e-9)
        first_curve = np.argmax(np.abs(r.kappa_ref) > 0)
        assert e[first_curve] < 0.02  # settled before the lane change at 80 m
        assert np.max(e[first_curve:]) < 0.4


def test_speed_may_vary_and_stop(path):
    """The ego stops for 5 s halfway and drives on: the progress-indexed reference waits for it."""
    def speed(t, s):
        return 0.0 if 150.0 <= s and 55.0 <= t < 60.0 else (1.0 if t < 10.0 else 4.0)

    r = track(path, speed=speed, model="paper")
    assert r.reached_end and r.max_abs_error <= 0.4
    stopped = r.v == 0.0
    assert stopped.sum() > 50 and np.ptp(r.s[stopped]) < 1e-9 and np.ptp(r.phi[stopped]) == 0.0


def test_steering_actuator_with_and_without_rate_constraint():
    """The plant's wheels obey the actuator's rate limit; the lag (not modelled by the plain MPC)
    costs the bicycle accuracy; a rate constraint tight enough to bind (0.35 rad/s, which the
    unconstrained commands exceed) holds on the commands."""
    path = r11_r15_like_path()
    rate = 0.5
    act = ActuatorParams(rate_limit_rad_s=rate, time_constant_s=0.1)
    plain = track(path, model="bicycle")
    lagged = track(path, model="bicycle", actuator=act)
    assert lagged.reached_end and lagged.failed_solves == 0
    assert np.all(np.abs(np.diff(lagged.phi_actual)) <= rate * 0.05 + 1e-9)
    assert np.max(np.abs(lagged.phi - lagged.phi_actual)) > 0.0
    assert lagged.max_abs_error > plain.max_abs_error
    tight = 0.35
    assert np.max(np.abs(np.diff(lagged.phi))) > tight * 0.05  # the constraint below is active
    aware = track(path, model="bicycle", actuator=act, mpc=MpcParams(steering_rate_limit_rad_s=tight))
    assert aware.reached_end and aware.failed_solves == 0
    assert np.all(np.abs(np.diff(aware.phi)) <= tight * 0.05 + 1e-6)


def test_figures_11_to_14_are_written(runs, path, tmp_path):
    files = write_track_result_figures(runs["paper"], path, tmp_path)
    assert len(files) == 4
    for f in files:
        with open(f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name", MODELS)
def test_stopping_inside_a_turn_keeps_the_tracking(path, runs, name):
    """Braking to a stop 4 m into the first turn, standing 5 s and driving on costs (almost) no
    accuracy: the horizon is predicted at the floor speed, so the correction does not fade."""
    turn_start = next(m.s_start for m in plan(load_network(fig1_net_path()), "r11", "r15").maneuvers
                      if m.kind == "turn")
    stop_s, state = turn_start + 4.0, {}

    def speed(t, s):
        if "t_stop" not in state:
            if s >= stop_s - 1e-3:
                state["t_stop"] = t
                return 0.0
            return min(3.0, math.sqrt(2.0 * 1.0 * max(stop_s - s, 0.0)))
        return 0.0 if t < state["t_stop"] + 5.0 else min(3.0, 1.5 * (t - state["t_stop"] - 5.0))

    r = track(path, speed=speed, model=name)
    assert r.reached_end and np.count_nonzero(r.v == 0.0) >= 100
    assert r.max_abs_error <= runs[name].max_abs_error + 0.02


def test_actuator_model_in_the_mpc_recovers_the_accuracy(path):
    """The MPC that predicts the actuator's lag (state augmented with the wheels' angle) keeps the
    bicycle on r11 -> r15 at 3 m/s within at most half the error of the MPC that ignores it, and
    both models within 0.4 m; commands keep the plain MPC's bounds."""
    act = ActuatorParams(rate_limit_rad_s=0.5, time_constant_s=0.1)
    lagged = track(path, speed=3.0, model="bicycle", actuator=act)
    for name in MODELS:
        r = track(path, speed=3.0, model=name, actuator=act, mpc=MpcParams(actuator=act))
        assert r.reached_end and r.failed_solves == 0
        assert r.max_abs_error <= 0.4
        u_max = steering_limit(MpcController(path, model=name).model, VehicleParams())
        assert np.all(np.abs(r.phi) <= u_max + 1e-9)
        assert np.all(np.abs(r.phi - r.phi_ref) <= MpcParams().du_max_rad + 1e-9)
        if name == "bicycle":
            assert r.max_abs_error <= 0.5 * lagged.max_abs_error


def test_actuator_model_with_the_rate_constraint():
    """The rate constraint on successive commands holds with the actuator model too."""
    rate = 0.5
    act = ActuatorParams(rate_limit_rad_s=rate, time_constant_s=0.1)
    r = track(r11_r15_like_path(), model="bicycle", actuator=act,
              mpc=MpcParams(actuator=act, steering_rate_limit_rad_s=rate))
    assert r.reached_end and r.failed_solves == 0 and r.max_abs_error <= 0.4
    assert np.all(np.abs(np.diff(r.phi)) <= rate * 0.05 + 1e-7)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("actuator_mpc", [False, True])
def test_reverse_tracking_converges(name, actuator_mpc):
    """A reverse piece (gear -1, v < 0): an offset start converges onto the path, with and without
    the MPC's actuator model (the reverse horizon of control.reverse_mpc)."""
    from sumo_crossroads.control import reverse_mpc
    from sumo_crossroads.geometry import Path, Pose, turn

    piece = Path.line(Pose(0.0, 0.0, 0.3), 10.0)
    piece = piece + turn(piece.end_pose, 0.8, 6.0, 0.2)
    piece = piece + Path.line(piece.end_pose, 10.0)
    act = ActuatorParams(rate_limit_rad_s=0.5, time_constant_s=0.1)
    mpc = reverse_mpc(MpcParams(actuator=act if actuator_mpc else None))
    r = track(piece, 2.0, name, mpc=mpc, gear=-1, initial_offset=0.2, actuator=act if actuator_mpc else None)
    assert r.reached_end and r.failed_solves == 0
    assert np.all(r.v < 0)
    assert np.max(np.abs(r.lateral_error[-20:])) < 0.05
    assert r.max_abs_error < 0.3

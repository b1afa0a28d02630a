"""Vehicle models, linearisation, condensed QP and its OSQP solution (KKT / brute force)."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sumo_crossroads.control import (MODELS, ActuatorParams, MpcController, MpcParams, Reference, VehicleParams,
                                     actuator_jacobians,
                                     ackermann_angles, condense, condensed_qp, euler_jacobians, euler_step,
                                     rk4_step, steering_limit, vehicle_model)
from sumo_crossroads.errors import ControlError
from sumo_crossroads.geometry import Path, Pose, lane_change, turn

VEHICLE = VehicleParams()
angles = st.floats(-math.pi, math.pi)
steer = st.floats(-0.25, 0.25)
speeds = st.floats(0.5, 15.0)


@pytest.fixture(scope="module")
def turn_path():
    p = Path.line(Pose(0.0, 0.0, 0.3), 20.0)
    p = p + lane_change(p.end_pose, 3.0, 15.0, 0.2)
    p = p + turn(p.end_pose, math.pi / 2, 5.0, 0.2)
    p = p + turn(p.end_pose, -math.pi / 2, 5.0, 0.2)
    return p + Path.line(p.end_pose, 30.0)


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=60)
@given(theta=angles, phi=steer, v=speeds)
def test_euler_jacobians_match_finite_differences(name, theta, phi, v):
    model, T, h = vehicle_model(name), 0.05, 1e-6
    A, B = euler_jacobians(model, theta, phi, v, T)
    x = np.array([1.0, -2.0, theta])
    fd_A = np.column_stack([(euler_step(model, x + h * e, phi, v, T) - euler_step(model, x - h * e, phi, v, T))
                            / (2 * h) for e in np.eye(3)])
    fd_B = (euler_step(model, x, phi + h, v, T) - euler_step(model, x, phi - h, v, T)) / (2 * h)
    np.testing.assert_allclose(A[0], fd_A, atol=1e-8)
    np.testing.assert_allclose(B[0], fd_B, atol=1e-8)


def test_paper_jacobians_are_eqs_14_15():
    model, theta, phi, v, T = vehicle_model("paper"), 0.7, 0.1, 3.0, 0.05
    A, B = euler_jacobians(model, theta, phi, v, T)
    a = theta + phi
    np.testing.assert_allclose(A[0], [[1, 0, -v * T * math.sin(a)], [0, 1, v * T * math.cos(a)], [0, 0, 1]])
    np.testing.assert_allclose(B[0], [-v * T * math.sin(a), v * T * math.cos(a),
                                      2 * v * T / VEHICLE.wheelbase_m * math.cos(phi)])


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=30)
@given(phi=st.floats(-0.25, 0.25).filter(lambda p: abs(p) > 1e-3), theta=angles)
def test_rk4_constant_steering_drives_the_models_curvature(name, phi, theta):
    """A constant steering drives a circle of radius 1 / curvature(phi); steering inverts curvature."""
    model, v, T = vehicle_model(name), 3.0, 0.05
    kappa = float(model.curvature(phi))
    assert float(model.steering(kappa)) == pytest.approx(phi, abs=1e-12)
    x = np.array([0.0, 0.0, theta])
    motion = theta + float(model.slip(phi))
    centre = np.array([-math.sin(motion), math.cos(motion)]) / kappa
    for _ in range(100):
        x = rk4_step(model, x, phi, v, T)
    assert np.hypot(*(x[:2] - centre)) == pytest.approx(1 / abs(kappa), rel=1e-7)


def test_steering_limit_gives_kappa_max():
    for name in MODELS:
        model = vehicle_model(name)
        assert float(model.curvature(steering_limit(model, VEHICLE))) == pytest.approx(VEHICLE.kappa_max)
    with pytest.raises(ControlError):
        steering_limit(vehicle_model("paper"), VehicleParams(kappa_max=1.0))


@given(phi=st.floats(-0.4, 0.4))
def test_ackermann_angles_corrected_eq21(phi):
    """Inner wheel steers more; for the bicycle the mean of the cotangents is the bicycle's (R / D)."""
    left, right = ackermann_angles(phi, vehicle_model("bicycle"), VEHICLE)
    if abs(phi) < 1e-9:
        assert abs(left) < 1e-9 and abs(right) < 1e-9
        return
    inner, outer = (left, right) if phi > 0 else (right, left)
    assert abs(inner) > abs(outer) and np.sign(inner) == np.sign(outer) == np.sign(phi)
    assert (1 / math.tan(left) + 1 / math.tan(right)) / 2 == pytest.approx(1 / math.tan(phi), rel=1e-9)


def test_actuator_lags_and_rate_limits():
    model, act = vehicle_model("bicycle"), ActuatorParams(rate_limit_rad_s=0.5, time_constant_s=0.1)
    x, phi_act = np.zeros(3), 0.0
    for _ in range(4):
        x, new = rk4_step(model, x, 0.2, 3.0, 0.05, act, phi_act)
        assert 0.0 < new - phi_act <= 0.5 * 0.05 + 1e-12
        phi_act = new
    assert phi_act < 0.2


def test_params_are_validated():
    for bad in (dict(wheelbase_m=0.0), dict(kappa_max=-0.2), dict(length_m=2.0)):
        with pytest.raises(ValueError):
            VehicleParams(**bad)
    for bad in (dict(horizon=0), dict(r=0.0), dict(q_diag=(1.0, 2.0)), dict(steering_rate_limit_rad_s=-1.0)):
        with pytest.raises(ValueError):
            MpcParams(**bad)
    with pytest.raises(ValueError):
        vehicle_model("unicycle")
    with pytest.raises(ValueError):
        ActuatorParams(time_constant_s=0.0)


@settings(max_examples=40)
@given(A_ref=st.lists(st.tuples(angles, steer), min_size=1, max_size=7), seed=st.integers(0, 2**31))
def test_condensed_prediction_equals_rollout(A_ref, seed):
    theta, phi = np.array(A_ref).T
    A, B = euler_jacobians(vehicle_model("paper"), theta, phi, 3.0, 0.05)
    rng = np.random.default_rng(seed)
    x0, U = rng.normal(size=3), rng.normal(size=len(A_ref))
    Abar, Bbar = condense(A, B)
    x, rollout = x0, []
    for j in range(len(A_ref)):
        x = A[j] @ x + B[j] * U[j]
        rollout.append(x)
    np.testing.assert_allclose(Abar @ x0 + Bbar @ U, np.concatenate(rollout), atol=1e-12)


def _states_near(path, rng, n, spread=0.6):
    s = rng.uniform(0.0, path.length - 5.0, n)
    x, y, th, _ = path.evaluate(s)
    return s, np.column_stack([x + rng.normal(0, spread, n), y + rng.normal(0, spread, n),
                               th + rng.normal(0, 0.3, n)])


@pytest.mark.parametrize("name", MODELS)
def test_controller_qp_is_the_condensed_qp_of_section_6(turn_path, name):
    """The controller's closed-form H, f equal H = 2(Bbar'QbarBbar + Rbar), f = 2Bbar'QbarAbar x0."""
    mpc = MpcParams(prediction_speed_floor_mps=0.0)  # linearised at the actual v
    ctl = MpcController(turn_path, VEHICLE, mpc, name)
    rng = np.random.default_rng(1)
    for s, state in zip(*_states_near(turn_path, rng, 40)):
        v = rng.uniform(0.5, 10.0)
        qp = ctl.qp(state, s, v)
        Abar, Bbar = condense(qp.A, qp.B)
        H, f = condensed_qp(Abar, Bbar, qp.x0, mpc.q_diag, mpc.r, mpc.weight_base)
        np.testing.assert_allclose(qp.H, H, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(qp.f, f, rtol=1e-12, atol=1e-9)
        # the linearisation is the model's, at the reference horizon points s + v T j
        x_r, y_r, th_r, phi_r, _, _ = ctl.reference.at(s + v * mpc.sampling_period_s * np.arange(mpc.horizon))
        A, B = euler_jacobians(ctl.model, th_r, phi_r, v, mpc.sampling_period_s)
        np.testing.assert_allclose(qp.A, A, atol=1e-5)
        np.testing.assert_allclose(qp.B, B, atol=1e-5)
        np.testing.assert_allclose(qp.x0[:2], state[:2] - [x_r[0], y_r[0]], atol=1e-9)


def _box_qp_by_enumeration(H, f, lb, ub):
    """Exact minimiser of 1/2 U'HU + f'U on a box: try every free/lower/upper assignment (3^N)."""
    n = f.size
    for assign in itertools.product((0, -1, 1), repeat=n):
        a = np.array(assign)
        U = np.where(a == -1, lb, np.where(a == 1, ub, 0.0))
        free = a == 0
        if free.any():
            U[free] = np.linalg.solve(H[np.ix_(free, free)], -(f[free] + H[np.ix_(free, ~free)] @ U[~free]))
        g = H @ U + f
        if (np.all(U >= lb - 1e-12) and np.all(U <= ub + 1e-12)
                and np.all(g[a == -1] >= -1e-9) and np.all(g[a == 1] <= 1e-9)):
            return U
    raise AssertionError("no KKT point found")


@pytest.mark.parametrize("name", MODELS)
def test_osqp_step_matches_brute_force_box_qp(turn_path, name):
    """u0 from OSQP equals the exact box-QP minimiser to 1e-6, with bounds active and inactive."""
    ctl = MpcController(turn_path, VEHICLE, MpcParams(), name, strict=True)
    rng = np.random.default_rng(2)
    active = 0
    for s, state in zip(*_states_near(turn_path, rng, 60, spread=1.5)):
        qp = ctl.qp(state, s, 3.0)
        U = _box_qp_by_enumeration(qp.H, qp.f, qp.l, qp.u)
        g = qp.H @ U + qp.f  # KKT: stationarity where free, sign of the multiplier where active
        free = (U > qp.l + 1e-9) & (U < qp.u - 1e-9)
        assert np.all(np.abs(g[free]) <= 1e-6 * np.abs(qp.H).max())
        active += int(not free.all())
        phi = ctl.step(state, s, 3.0)
        assert phi - qp.phi_ref[0] == pytest.approx(U[0], abs=1e-6)
    assert 5 <= active <= 55  # the sample exercises both cases


def test_empty_bounds_raise_control_error(turn_path):
    with pytest.raises(ControlError, match="empty steering bounds"):
        MpcController(turn_path, VehicleParams(kappa_max=0.02), MpcParams(), "paper")


def test_failed_solve_falls_back_to_feedforward_or_raises(turn_path):
    """OSQP stopped after one iteration at a tiny tolerance reports no solution: counted, phi_ref used."""
    mpc = MpcParams(max_iter=1, eps_abs=1e-12, eps_rel=0.0)
    ctl = MpcController(turn_path, VEHICLE, mpc, "paper")
    s = 40.0
    x, y, th, _ = turn_path.evaluate(s)
    phi = ctl.step((x, y + 1.0, th), s, 3.0)
    assert ctl.failed_solves == 1 and ctl.last_status != 1
    assert phi == pytest.approx(float(ctl.reference.at(s)[3]))
    strict = MpcController(turn_path, VEHICLE, mpc, "paper", strict=True)
    with pytest.raises(ControlError, match="OSQP"):
        strict.step((x, y + 1.0, th), s, 3.0)


def test_standstill_holds_the_steering(turn_path):
    ctl = MpcController(turn_path, VEHICLE, MpcParams(), "bicycle")
    x, y, th, _ = turn_path.evaluate(45.0)
    phi = ctl.step((x, y + 0.3, th), 45.0, 3.0)
    assert ctl.step((x + 5.0, y - 2.0, th + 1.0), 45.0, 0.0) == phi
    with pytest.raises(ControlError):
        ctl.step((x, y, th), 45.0, math.nan)


def test_reference_is_indexed_by_progress(turn_path):
    """The horizon spacing is v T: at v = 0 all points sit at s; the reference never runs ahead."""
    model = vehicle_model("paper")
    ref = Reference.from_path(turn_path, model, 0.05)
    s = np.linspace(0, turn_path.length, 997)
    x, y, psi, kappa = turn_path.evaluate(s)
    rx, ry, th, phi, k, ps = ref.at(s)
    assert np.max(np.hypot(rx - x, ry - y)) < 1e-4
    np.testing.assert_allclose(th, ps - phi, atol=1e-12)  # theta_ref = psi - phi_ref under Eq. 8
    ctl = MpcController(ref, VEHICLE, MpcParams(min_speed_mps=0.0, prediction_speed_floor_mps=0.0), "paper")
    qp = ctl.qp((x[500], y[500], th[500]), s[500], 1e-9)
    assert np.ptp(qp.phi_ref) < 1e-9


@pytest.mark.parametrize("gear", [1, -1])
@pytest.mark.parametrize("name", MODELS)
def test_reference_is_a_trajectory_of_the_model(turn_path, name, gear):
    """theta_ref' = gear curvature(phi_ref) along s (the model's own heading rate), the guiding
    point's direction of motion theta_ref + slip(phi_ref) is the path's tangent, and on the arc
    phi_ref settles to the model's steering for the curvature (forward a lag behind it,
    reversing a lead ahead of it)."""
    model = vehicle_model(name)
    ref = Reference.from_path(turn_path, model, 0.05, gear)
    rate = np.gradient(ref.theta_ref, ref.s)
    np.testing.assert_allclose(rate[1:-1], gear * model.curvature(ref.phi_ref)[1:-1], atol=2e-3)
    np.testing.assert_allclose(ref.theta_ref + model.slip(ref.phi_ref), ref.psi, atol=1e-12)
    steady = model.steering(gear * ref.kappa)
    on_arc = np.abs(np.gradient(ref.kappa, ref.s)) < 1e-9
    far = np.array([np.min(np.abs(ref.s[i] - ref.s[~on_arc])) > 8.0 if (~on_arc).any() else True
                    for i in range(ref.s.size)])
    assert far.any()
    np.testing.assert_allclose(ref.phi_ref[on_arc & far], steady[on_arc & far], atol=1e-3)
    assert np.all(np.abs(ref.phi_ref) <= np.max(np.abs(steady)) + 1e-9)


@pytest.mark.parametrize("gear", [1, -1])
@pytest.mark.parametrize("name", MODELS)
def test_rear_axle_reference_is_a_trajectory_of_the_model(turn_path, name, gear):
    """Reference.following_rear_axle (a multi-point turn's pieces): driving the model open loop
    (RK4 in time, |v| = 1 m/s, so progress = time) with the reference's phi_ref, the rear axle
    stays on the path and the yaw is the path's heading (plus pi reversing), the guiding point
    is the model's offset ahead of the rear axle, and path_s <-> s round-trip."""
    model = vehicle_model(name)
    ref = Reference.following_rear_axle(turn_path, model, 0.05, gear)
    a = model.guiding_point_ahead_of_rear_axle_m()
    assert ref.axle_offset_m == a and ref.to_path_s(ref.length) == pytest.approx(turn_path.length)
    dt, state = 0.005, np.array([ref.x[0], ref.y[0], ref.theta_ref[0]])
    worst_off = worst_yaw = 0.0
    for k in range(int(ref.length / dt)):
        phi = float(np.interp(k * dt + 0.5 * dt, ref.s, ref.phi_ref))
        state = rk4_step(model, state, phi, float(gear), dt)
        rear = state[:2] - a * np.array([math.cos(state[2]), math.sin(state[2])])
        sp, off = turn_path.project(rear, s_hint=ref.to_path_s((k + 1) * dt))
        heading = turn_path.evaluate(sp)[2] + (math.pi if gear < 0 else 0.0)
        worst_off = max(worst_off, abs(off))
        worst_yaw = max(worst_yaw, abs(math.remainder(state[2] - heading, 2 * math.pi)))
    assert worst_off < 5e-3 and worst_yaw < 2e-3, (worst_off, worst_yaw)
    for s in (0.0, 3.3, 17.0, ref.length - 0.01):
        assert ref.from_path_s(ref.to_path_s(s)) == pytest.approx(s, abs=1e-9)
        x, y, th, *_ = ref.at(s)
        px, py, pth, _ = turn_path.evaluate(ref.to_path_s(s))
        assert math.hypot(x - a * math.cos(th) - px, y - a * math.sin(th) - py) < 1e-3


@pytest.mark.parametrize("name", MODELS)
def test_slow_vehicle_is_predicted_at_the_floor_speed(turn_path, name):
    """Below prediction_speed_floor_mps the QP is the one at the floor speed (a horizon over the
    same stretch of path); above it, the one at the actual speed."""
    floor = 3.0
    ctl = MpcController(turn_path, VEHICLE, MpcParams(prediction_speed_floor_mps=floor), name)
    plain = MpcController(turn_path, VEHICLE, MpcParams(prediction_speed_floor_mps=0.0), name)
    s0 = 22.0
    x, y, th, _ = turn_path.evaluate(s0)
    state = (x + 0.1, y - 0.2, th + 0.05)
    for v in (0.1, 1.0, 2.9):
        np.testing.assert_allclose(ctl.qp(state, s0, v).H, plain.qp(state, s0, floor).H, rtol=1e-12)
        np.testing.assert_allclose(ctl.qp(state, s0, v).f, plain.qp(state, s0, floor).f, rtol=1e-12)
    np.testing.assert_allclose(ctl.qp(state, s0, 5.0).H, plain.qp(state, s0, 5.0).H, rtol=1e-12)
    assert not np.allclose(plain.qp(state, s0, 1.0).H, plain.qp(state, s0, floor).H)


ACT = ActuatorParams(rate_limit_rad_s=0.5, time_constant_s=0.1)


def _lagged_euler_step(model, z, u, v, T, tau):
    """The augmented discrete model: Euler kinematics driven by the wheels' angle z[3], Euler lag."""
    return np.array([*euler_step(model, z[:3], z[3], v, T), z[3] + (T / tau) * (u - z[3])])


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=40)
@given(theta=angles, phi=steer, v=speeds, u=steer)
def test_actuator_jacobians_match_finite_differences(name, theta, phi, v, u):
    model, T, h = vehicle_model(name), 0.05, 1e-6
    At, Bt = actuator_jacobians(*euler_jacobians(model, theta, phi, v, T), T, ACT.time_constant_s)
    z = np.array([1.0, -2.0, theta, phi])
    step = lambda z, u: _lagged_euler_step(model, z, u, v, T, ACT.time_constant_s)  # noqa: E731
    fd_A = np.column_stack([(step(z + h * e, u) - step(z - h * e, u)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(At[0], fd_A, atol=1e-8)
    np.testing.assert_allclose(Bt[0], (step(z, u + h) - step(z, u - h)) / (2 * h), atol=1e-8)


@pytest.mark.parametrize("name", MODELS)
def test_actuator_qp_is_the_condensed_qp_of_the_augmented_model(turn_path, name):
    """With the actuator model, H and f are the section-6 QP of x~ = [ex, ey, etheta, phi - phi_ref]:
    1/2 U'HU + f'U equals the weighted cost of a step-by-step rollout of the augmented linear model
    (up to the constant of U = 0), A_j, B_j are the augmented Euler Jacobians at the horizon's
    reference points, and u_ref keeps the Euler lag on phi_ref."""
    mpc = MpcParams(prediction_speed_floor_mps=0.0, actuator=ACT, q_phi=200.0)
    ctl = MpcController(turn_path, VEHICLE, mpc, name)
    T, N, a = mpc.sampling_period_s, mpc.horizon, mpc.sampling_period_s / ACT.time_constant_s
    q = np.array([*mpc.q_diag, mpc.q_phi])
    rng = np.random.default_rng(3)
    for s, state in zip(*_states_near(turn_path, rng, 30)):
        v = rng.uniform(0.5, 10.0)
        x_r, y_r, th_r, phi_r, _, _ = ctl.reference.at(s + v * T * np.arange(N + 1))
        phi_actual = phi_r[0] + rng.normal(0.0, 0.05)
        qp = ctl.qp(state, s, v, phi_actual)
        At, Bt = actuator_jacobians(*euler_jacobians(ctl.model, th_r[:N], phi_r[:N], v, T), T, ACT.time_constant_s)
        np.testing.assert_allclose(qp.A, At, atol=1e-5)
        np.testing.assert_allclose(qp.B, Bt, atol=1e-5)
        np.testing.assert_allclose(qp.x0, [state[0] - x_r[0], state[1] - y_r[0],
                                           math.remainder(state[2] - th_r[0], 2 * math.pi), phi_actual - phi_r[0]],
                                   atol=1e-9)
        np.testing.assert_allclose(qp.phi_ref + a * (qp.u_ref - qp.phi_ref), phi_r[1:], atol=1e-9)

        def cost(U):
            z, J = qp.x0, mpc.r * float(U @ U)
            for j in range(N):
                z = qp.A[j] @ z + qp.B[j] * U[j]
                J += mpc.weight_base ** j * float(z @ (q * z))
            return J

        for U in rng.normal(0.0, 0.1, (3, N)):
            assert 0.5 * U @ qp.H @ U + qp.f @ U == pytest.approx(cost(U) - cost(np.zeros(N)), rel=1e-9, abs=1e-9)
        Abar, Bbar = condense(qp.A, qp.B)
        H, f = condensed_qp(Abar, Bbar, qp.x0, q, mpc.r, mpc.weight_base)
        np.testing.assert_allclose(qp.H, H, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(qp.f, f, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", MODELS)
def test_actuator_osqp_step_matches_brute_force_box_qp(turn_path, name):
    """With the actuator model, the command is u_ref + the exact box-QP minimiser (to 1e-6); the box
    is the plain MPC's on the command (phi_ref +- 0.2 rad within the steering limit)."""
    ctl = MpcController(turn_path, VEHICLE, MpcParams(actuator=ACT), name, strict=True)
    plain = MpcController(turn_path, VEHICLE, MpcParams(), name)
    rng = np.random.default_rng(4)
    active = 0
    for s, state in zip(*_states_near(turn_path, rng, 60, spread=1.5)):
        phi_actual = float(ctl.reference.at(s)[3]) + rng.normal(0.0, 0.1)
        qp = ctl.qp(state, s, 3.0, phi_actual)
        box = plain.qp(state, s, 3.0)
        np.testing.assert_allclose(qp.phi_ref, box.phi_ref, atol=1e-12)
        np.testing.assert_allclose(qp.u_ref + qp.l, box.phi_ref + box.l, atol=1e-12)
        np.testing.assert_allclose(qp.u_ref + qp.u, box.phi_ref + box.u, atol=1e-12)
        U = _box_qp_by_enumeration(qp.H, qp.f, qp.l, qp.u)
        active += int(np.any(U <= qp.l + 1e-9) or np.any(U >= qp.u - 1e-9))
        assert ctl.step(state, s, 3.0, phi_actual) - qp.u_ref[0] == pytest.approx(U[0], abs=1e-6)
    assert 5 <= active <= 55


def test_actuator_params_of_the_mpc_are_validated():
    for bad in (dict(actuator=0.1), dict(q_phi=-1.0), dict(q_phi=float("nan"))):
        with pytest.raises(ValueError):
            MpcParams(**bad)


@pytest.mark.parametrize("name", MODELS)
def test_progress_past_the_path_end_holds_the_end_reference(turn_path, name):
    """Path.project may return s beyond the end: the horizon then stays at the path's end."""
    ctl = MpcController(turn_path, VEHICLE, MpcParams(), name)
    x, y, th, _ = turn_path.evaluate(turn_path.length)
    end = ctl.qp((x, y, th), turn_path.length, 3.0)
    past = ctl.qp((x, y, th), turn_path.length + 0.5, 3.0)
    np.testing.assert_allclose(past.H, end.H, rtol=1e-9)
    np.testing.assert_allclose(past.f, end.f, atol=1e-12)
    assert math.isfinite(ctl.step((x, y, th), turn_path.length + 0.5, 3.0))


@pytest.mark.parametrize("rate", [None, 0.5])
def test_public_osqp_api_fallback_steers_as_the_extension_call(turn_path, rate):
    """`OSQP._solver` is private: without it the controller goes through OSQP's public update /
    solve, and steers the same closed loop (to the solver's tolerance)."""
    mpc = MpcParams(steering_rate_limit_rad_s=rate)
    fast, public = MpcController(turn_path, mpc=mpc), MpcController(turn_path, mpc=mpc)
    assert fast._qp.low is not None  # the extension's solver object is there to be bypassed
    public._qp.low = None
    state, s, phis = np.array([0.3, -0.4, 0.35]), 0.0, []
    for _ in range(300):
        a = fast.step(tuple(state), s, 3.0)
        b = public.step(tuple(state), s, 3.0)
        assert b == pytest.approx(a, abs=1e-6)
        phis.append(a)
        state = rk4_step(fast.model, state, a, 3.0, mpc.sampling_period_s)
        s, _e = turn_path.project(state[:2], s_hint=s)
    assert public.failed_solves == fast.failed_solves == 0 and public.solves == 300
    assert np.ptp(phis) > 0.05  # it steered: the comparison covers the turns, not only a straight


def test_step_rows_built_at_set_up_steer_as_those_built_at_the_first_step(turn_path):
    eager, lazy = MpcController(turn_path), MpcController(turn_path)
    assert "_rows" not in eager.__dict__
    eager.build_step_rows()
    assert "_rows" in eager.__dict__ and "_rows" not in lazy.__dict__
    state, s = np.array([0.2, -0.1, 0.3]), 0.0
    for _ in range(50):
        a, b = eager.step(tuple(state), s, 3.0), lazy.step(tuple(state), s, 3.0)
        assert a == b
        state = rk4_step(eager.model, state, a, 3.0, eager.mpc.sampling_period_s)
        s, _e = turn_path.project(state[:2], s_hint=s)

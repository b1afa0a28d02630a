"""Benchmark: one MPC controller step (reference lookup, linearisation, condensed H and f, OSQP
update + solve) over a closed-loop run of the r11 -> r15-shaped path, against the same QP
formulated and solved with cvxpy (the `bench` extra); and the step of the MPC with the actuator
model (state augmented with the steering angle) on the bicycle with the actuator in the plant.

    python tools/bench_control.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sumo_crossroads.control import (ActuatorParams, MpcController, MpcParams, VehicleParams, r11_r15_like_path,
                                     track)


def _replay_times(path, result, model, passes, mpc: MpcParams = MpcParams()):
    """Per-step times (us) of a fresh controller fed the recorded (state, s, v) sequence (and the
    wheels' angle phi_actual when the controller has the actuator model)."""
    ctl = MpcController(path, VehicleParams(), mpc, model)
    phi_act = result.phi_actual.tolist() if mpc.actuator is not None else [None] * result.t.size
    seq = list(zip(zip(result.x.tolist(), result.y.tolist(), result.theta.tolist()),
                   result.s.tolist(), result.v.tolist(), phi_act))
    times = []
    clock = time.perf_counter_ns
    for _ in range(passes):
        ctl.reset()
        for state, s, v, phi_actual in seq:
            t0 = clock()
            ctl.step(state, s, v, phi_actual)
            times.append(clock() - t0)
    return np.asarray(times, dtype=float) / 1e3, ctl


def _cvxpy_times(ctl, result, stride):
    import cvxpy as cp

    times, diffs = [], []
    for k in range(0, result.t.size, stride):
        state = (result.x[k], result.y[k], result.theta[k])
        qp = ctl.qp(state, result.s[k], result.v[k])
        ours = ctl.step(state, result.s[k], result.v[k])
        t0 = time.perf_counter_ns()
        U = cp.Variable(qp.H.shape[0])
        problem = cp.Problem(cp.Minimize(0.5 * cp.quad_form(U, cp.psd_wrap(qp.H)) + qp.f @ U),
                             [qp.C @ U >= qp.l, qp.C @ U <= qp.u])
        problem.solve(solver=cp.OSQP, eps_abs=1e-7, eps_rel=1e-7, polishing=False)
        times.append(time.perf_counter_ns() - t0)
        diffs.append(abs(qp.phi_ref[0] + U.value[0] - ours))
    return np.asarray(times, dtype=float) / 1e3, float(np.max(diffs))


def _has_cvxpy() -> bool:
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        return False
    return True


def run(quick: bool) -> dict:
    """The step times of both models and of the actuator MPC; the cvxpy baseline only where cvxpy
    is installed (`pip install -e ".[bench]"`), else its figures are None."""
    path = r11_r15_like_path()
    out = {}
    has_cvxpy = _has_cvxpy()
    for model in ("paper", "bicycle"):
        result = track(path, speed=3.0, model=model)
        us, ctl = _replay_times(path, result, model, passes=1 if quick else 3)
        curved = np.tile(np.abs(result.kappa_ref) > 0, us.size // result.t.size)
        cv_us, diff = _cvxpy_times(ctl, result, stride=60 if quick else 10) if has_cvxpy else (None, None)
        out[model] = {
            "steps": int(us.size),
            "step_median_us": float(np.median(us)),
            "step_p90_us": float(np.percentile(us, 90)),
            "step_median_curved_us": float(np.median(us[curved])),
            "step_median_straight_us": float(np.median(us[~curved])),
            "cvxpy_median_us": float(np.median(cv_us)) if cv_us is not None else None,
            "speedup": float(np.median(cv_us) / np.median(us)) if cv_us is not None else None,
            "max_input_difference_rad": diff,
            "max_abs_error_m": result.max_abs_error,
        }
    act = ActuatorParams()
    mpc = MpcParams(actuator=act)
    result = track(path, speed=3.0, model="bicycle", actuator=act, mpc=mpc)
    us, _ = _replay_times(path, result, "bicycle", passes=1 if quick else 3, mpc=mpc)
    out["actuator_mpc"] = {"steps": int(us.size), "step_median_us": float(np.median(us)),
                           "step_p90_us": float(np.percentile(us, 90)),
                           "max_abs_error_m": result.max_abs_error}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one replay pass and fewer cvxpy solves")
    args = parser.parse_args(argv)
    out = run(args.quick)
    a = out.pop("actuator_mpc")
    for model, r in out.items():
        baseline = (f"cvxpy {r['cvxpy_median_us']:.0f} us -> {r['speedup']:.0f}x; "
                    f"max |phi - phi_cvxpy| {r['max_input_difference_rad']:.1e} rad"
                    if r["cvxpy_median_us"] is not None else 'no cvxpy baseline (pip install -e ".[bench]")')
        print(f"{model}: controller step median {r['step_median_us']:.1f} us (p90 {r['step_p90_us']:.1f}, "
              f"curved {r['step_median_curved_us']:.1f}, straight {r['step_median_straight_us']:.1f}) "
              f"over {r['steps']} steps; {baseline}")
    print(f"bicycle, actuator in plant and MPC: controller step median {a['step_median_us']:.1f} us "
          f"(p90 {a['step_p90_us']:.1f}) over {a['steps']} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())

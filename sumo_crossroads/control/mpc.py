"""The linear time-varying MPC path tracker (paper sections 3-4, notes section 6), solved by OSQP."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from ..errors import ControlError
from .reference import Reference
from .vehicle import ActuatorParams, VehicleParams, actuator_jacobians, steering_limit, vehicle_model

_TWO_PI = 2.0 * math.pi
# the columns of MpcController.table, one row per reference sample: the reference pose, the
# Jacobians' columns divided by v T (Eq. 14-15) and the steering bounds on u~ = phi - phi_ref
TABLE_COLUMNS = ("x_ref", "y_ref", "theta_ref", "phi_ref", "jtheta_x", "jtheta_y", "jphi_x", "jphi_y",
                 "jphi_theta", "du_min", "du_max")
_COLUMNS = tuple(range(len(TABLE_COLUMNS)))  # their indices, unpacked into named locals where the step reads them

# The QP of one step (condensed, Eq. 16): the variables are the N steering deviations
#     U = (u~(k), ..., u~(k+N-1)),  u~(j) = phi(j) - phi_ref(j)
# (with the actuator model: the commanded steering's deviation from the feedforward u_ref(j));
# the predicted errors X = (x~(k+1), ..., x~(k+N)), x~ = (e_x, e_y, e_theta), are
# X = Abar x~(k) + Bbar U and do not appear as variables. Objective 1/2 U'HU + f'U with
# H = 2 (Bbar' Qbar Bbar + Rbar), f = 2 Bbar' Qbar Abar x~(k), both divided by 2R; constraints
# l <= C U <= u with C = I (|u~| <= du_max and the steering limit, the table's du_min / du_max),
# stacked with the successive differences of the commands when steering_rate_limit_rad_s is set.
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


@dataclass(frozen=True)
class MpcParams:
    """The paper's MPC (N 5, Q diag(300, 300, 500), R 5000, |u~| <= 0.2 rad) with T = 0.05 s.

    weight_base: Qbar = blkdiag(base^0 Q, ..., base^(N-1) Q). min_speed_mps: below it the
    steering is held. prediction_speed_floor_mps (beyond the paper): the horizon is predicted at
    max(v, this speed), so an ego slowing or stopping for traffic plans over the same stretch of
    path as at the paper's 3 m/s; with the actual v, B shrinks with v and the correction fades
    (measured: stopping 4 m into the first turn of r11 -> r15 raised the paper model's max error
    from 0.13 m to 0.31 m; with the floor it stays 0.13 m). 0 predicts at v. steering_rate_limit_rad_s (beyond the paper, off by default): a constraint
    on successive steering commands. reference_ds_m: spacing of the dense reference sampling.
    actuator (beyond the paper, off by default): the steering actuator the MPC predicts: the
    state is augmented with the wheels' angle (lag time_constant_s, Euler; its rate limit is not
    modelled, steering_rate_limit_rad_s may constrain the commands), the input is the commanded steering as a deviation from the feedforward that keeps
    the wheels on phi_ref, q_phi weights the steering state.
    """

    horizon: int = 5
    q_diag: tuple[float, float, float] = (300.0, 300.0, 500.0)
    r: float = 5000.0
    du_max_rad: float = 0.2
    sampling_period_s: float = 0.05
    weight_base: float = 2.0
    min_speed_mps: float = 0.05
    prediction_speed_floor_mps: float = 3.0
    steering_rate_limit_rad_s: float | None = None
    reference_ds_m: float = 0.05
    actuator: ActuatorParams | None = None
    q_phi: float = 0.0
    eps_abs: float = 1e-7
    eps_rel: float = 1e-7
    max_iter: int = 4000

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"MpcParams.horizon must be an integer >= 1, got {self.horizon!r}")
        if len(self.q_diag) != 3 or not all(math.isfinite(q) and q >= 0 for q in self.q_diag):
            raise ValueError(f"MpcParams.q_diag must be 3 finite weights >= 0, got {self.q_diag!r}")
        for name in ("r", "du_max_rad", "sampling_period_s", "weight_base", "reference_ds_m",
                     "eps_abs", "max_iter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MpcParams.{name} must be a positive finite number, got {value!r}")
        for name in ("min_speed_mps", "prediction_speed_floor_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"MpcParams.{name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.eps_rel) and self.eps_rel >= 0):
            raise ValueError(f"MpcParams.eps_rel must be >= 0, got {self.eps_rel!r}")
        rate = self.steering_rate_limit_rad_s
        if rate is not None and not (rate > 0):
            raise ValueError(f"MpcParams.steering_rate_limit_rad_s must be > 0 or None, got {rate!r}")
        if self.actuator is not None and not isinstance(self.actuator, ActuatorParams):
            raise ValueError(f"MpcParams.actuator must be ActuatorParams or None, got {self.actuator!r}")
        if not (math.isfinite(self.q_phi) and self.q_phi >= 0):
            raise ValueError(f"MpcParams.q_phi must be a finite weight >= 0, got {self.q_phi!r}")


def condense(A, B):
    """Abar (3N, 3), Bbar (3N, N) of X = Abar x~(k) + Bbar U from A_j (N, 3, 3), B_j (N, 3).

    The literal block definition of notes section 6; the controller builds the same matrices
    from their structure, and tests compare the two.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    N, n = B.shape
    Abar = np.zeros((n * N, n))
    Bbar = np.zeros((n * N, N))
    prod = np.eye(n)
    for j in range(1, N + 1):
        prod = A[j - 1] @ prod
        Abar[n * (j - 1):n * j] = prod
        for l in range(j):
            block = B[l]
            for i in range(l + 1, j):
                block = A[i] @ block
            Bbar[n * (j - 1):n * j, l] = block
    return Abar, Bbar


def condensed_qp(Abar, Bbar, x0, q_diag, r, weight_base=2.0):
    """H = 2 (Bbar' Qbar Bbar + Rbar), f = 2 Bbar' Qbar Abar x~(k) (Eq. 16, exponential weighting)."""
    N = Bbar.shape[1]
    qbar = np.concatenate([weight_base ** j * np.asarray(q_diag, dtype=float) for j in range(N)])
    H = 2.0 * (Bbar.T @ (qbar[:, None] * Bbar) + r * np.eye(N))
    f = 2.0 * Bbar.T @ (qbar * (Abar @ np.asarray(x0, dtype=float)))
    return H, f


@dataclass(frozen=True)
class QpData:
    """One step's QP: min 1/2 U'HU + f'U s.t. l <= C U <= u, and what it was built from
    (with the actuator model: A, B, x0 augmented, U the deviation from the feedforward u_ref)."""

    H: np.ndarray
    f: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    phi_ref: np.ndarray
    u_ref: np.ndarray | None = None


class _OsqpSolver:
    """OSQP set up once on the full dense upper-triangular pattern of H; values updated in place.

    The public `OSQP.update`/`solve` wrappers cost ~45 us per step in Python (a warning and a
    namespace of the whole info struct per solve), so the per-step calls go to the extension's
    solver object when osqp exposes it (1.x: `OSQP._solver`), else through the public API.
    """

    def __init__(self, N, C, l, u, mpc: MpcParams):
        rows, cols = np.triu_indices(N)
        order = np.lexsort((rows, cols))  # CSC: by column, then row
        self.triu_flat = (rows[order] * N + cols[order]).astype(np.intp)
        P = sp.csc_matrix((np.ones(rows.size), (rows[order], cols[order])), shape=(N, N))
        if P.nnz != rows.size:
            raise ControlError("OSQP setup: the pattern of H lost entries")
        self.nnz = P.nnz
        A = sp.csc_matrix(C)
        self.solver = osqp.OSQP()
        self.solver.setup(P, np.zeros(N), A, l, u, verbose=False, polishing=False, warm_starting=True,
                          scaling=0, rho=1.0, check_termination=5,
                          eps_abs=mpc.eps_abs, eps_rel=mpc.eps_rel, max_iter=mpc.max_iter)
        self.H = self.lb = self.ub = None
        self.low = getattr(self.solver, "_solver", None)
        if self.low is not None and not all(hasattr(self.low, a) for a in
                                            ("update_data_vec", "update_data_mat", "solve", "info", "solution")):
            self.low = None

    def solve(self, H, f, lb, ub):
        """First solution entry for lists H (upper triangle, CSC order), f, lb, ub.

        Returns (status_val, u0); status_val is None when OSQP refused the data. P is passed only
        when H changed (each change refactors the KKT matrix; on straights at constant speed H
        stays the same), the bounds likewise.
        """
        if len(H) != self.nnz:
            raise ControlError(f"OSQP update: {len(H)} values of H for {self.nnz} nonzeros")
        low = self.low
        if low is None:
            self.solver.update(Px=np.array(H), q=np.array(f), l=np.array(lb), u=np.array(ub))
            res = self.solver.solve(raise_error=False)
            return res.info.status_val, float(res.x[0])
        if lb != self.lb or ub != self.ub:
            err = low.update_data_vec(q=np.array(f), l=np.array(lb), u=np.array(ub))
            self.lb, self.ub = lb, ub
        else:
            err = low.update_data_vec(q=np.array(f), l=None, u=None)
        if H != self.H:
            err = err or low.update_data_mat(P_x=np.array(H), P_i=None, A_x=None, A_i=None)
            self.H = H
        if err:
            self.H = self.lb = self.ub = None
            return None, 0.0
        low.solve()
        return low.info.status_val, low.solution.x[0]


class MpcController:
    """Set up once per path; `step(state, s, v, phi_actual=None) -> phi` each sampling period.

    state = (x, y, theta) of the guiding point, s its progress along the path (Path.project),
    v the current speed, phi_actual the wheels' measured angle (used only with the actuator
    model `MpcParams.actuator`; None: they took the last command). The horizon's reference
    points are at s + v T j, j = 0..N-1. Below
    `min_speed_mps` the previous steering is held. A failed solve is counted in `failed_solves`
    and the feedforward phi_ref (clipped to the limits) is applied, or ControlError is raised
    when strict.

    The step works on Python floats: for N = 5 a numpy call (~1 us each) costs more than the
    arithmetic. H and f come in closed form from the structure of A_j (identity plus a third
    column), which `condense` / `condensed_qp` check in the tests. With the actuator model the
    step condenses the augmented model with numpy instead (`_build_lagged`).
    """

    def __init__(self, path, vehicle: VehicleParams = VehicleParams(), mpc: MpcParams = MpcParams(),
                 model: str = "paper", strict: bool = False):
        self.vehicle, self.mpc, self.strict = vehicle, mpc, strict
        self.model = vehicle_model(model, vehicle)
        self.reference = (path if isinstance(path, Reference)
                          else Reference.from_path(path, self.model, mpc.reference_ds_m))
        if self.reference.model_name != self.model.name:
            raise ValueError(f"reference built for model {self.reference.model_name!r}, not {model!r}")
        ref = self.reference
        self.u_max = steering_limit(self.model, vehicle)
        du = mpc.du_max_rad
        lb = np.maximum(-du, -self.u_max - ref.phi_ref)
        ub = np.minimum(du, self.u_max - ref.phi_ref)
        empty = lb > ub
        if empty.any():  # bounds interpolate between samples, so feasible samples suffice
            i = int(np.argmax(empty))
            raise ControlError(
                f"empty steering bounds at s = {ref.s[i]:.2f} m: phi_ref {ref.phi_ref[i]:.4f} rad is more "
                f"than {du} rad beyond the steering limit {self.u_max:.4f} rad (kappa {ref.kappa[i]:.4f} 1/m)")
        jt_x, jt_y = self.model.jac_theta(ref.theta_ref, ref.phi_ref)
        jp = np.broadcast_arrays(*self.model.jac_phi(ref.theta_ref, ref.phi_ref))
        tab = np.column_stack([ref.x, ref.y, ref.theta_ref, ref.phi_ref, jt_x, jt_y, *jp, lb, ub])
        dtab = np.vstack([np.diff(tab, axis=0), np.zeros((1, tab.shape[1]))])
        self._actuator = mpc.actuator
        if mpc.actuator is not None:
            self._setup_lagged()
        self.table, self.table_diff = tab, dtab  # the packed columns (TABLE_COLUMNS) and their steps to the next sample
        self._inv_ds = 1.0 / ref.ds
        self._max_pos = (ref.s.size - 1) * (1.0 - 1e-12)
        self._T = mpc.sampling_period_s
        self._v_floor = mpc.prediction_speed_floor_mps

        N = mpc.horizon
        self._N = N
        # H and f are built divided by 2R: Rbar becomes I and OSQP needs no scaling of its own
        w = [[mpc.weight_base ** j * q / mpc.r for j in range(N)] for q in mpc.q_diag]
        self._wx, self._wy, _ = w
        suffix = [[sum(wc[j:]) for j in range(N)] for wc in w]  # sums over the steps j..N-1
        self._W0x, self._W0y, self._W0t = suffix
        self._pairs = [(l, m, float(l == m)) for m in range(N) for l in range(m + 1)]  # CSC upper triangle
        self._rate = mpc.steering_rate_limit_rad_s
        C = np.eye(N)
        if self._rate is not None:
            C = np.vstack([C, np.eye(N) - np.eye(N, k=-1)])
        self._C = C
        self._qp = _OsqpSolver(N, C, -np.full(C.shape[0], du), np.full(C.shape[0], du), mpc)
        self._last = None
        self.phi_prev: float | None = None
        self.failed_solves = 0
        self.solves = 0
        self.last_status: int | None = None

    def __getattr__(self, name):
        # the table as rows of Python floats for the per-step scalar math, built on first use (a
        # controller stepped by sim.fleet's batch never needs them: tens of thousands of tuples,
        # which slow every later garbage collection)
        if name not in ("_rows", "_drows") or "table" not in self.__dict__:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self.build_step_rows()
        return self.__dict__[name]

    def build_step_rows(self) -> None:
        """Build the per-step rows now (set-up) rather than at the first step."""
        if "_rows" not in self.__dict__:
            self._rows = list(map(tuple, self.table.tolist()))
            self._drows = list(map(tuple, self.table_diff.tolist()))

    def _horizon(self, s: float, speed_T: float, n: int) -> list[tuple[tuple, tuple, float]]:
        """The reference at the n points of the horizon, speed_T apart from progress s on (held at
        its end): per point the table row r before it, the step d to the next row and the weight w,
        so that a column K reads r[K] + w * d[K] (linear between the dense samples)."""
        rows, drows, pmax = self._rows, self._drows, self._max_pos
        p = min(s * self._inv_ds, pmax) if s > 0.0 else 0.0  # Path.project may pass the end
        dp = speed_T * self._inv_ds
        i = int(p)
        out = [(rows[i], drows[i], p - i)]
        for _ in range(n - 1):
            p += dp
            if p > pmax:
                p = pmax
            i = int(p)
            out.append((rows[i], drows[i], p - i))
        return out

    def _build(self, state, s, v):
        """Upper triangle of H / (2R) (CSC order), f / (2R), l, u, phi_ref at j = 0..N-1 (lists),
        predicted at max(|v|, the prediction speed floor) with the sign of v (v < 0: reverse; the
        progress along the reference still grows)."""
        X_REF, Y_REF, THETA_REF, PHI_REF, JT_X, JT_Y, JP_X, JP_Y, JP_T, DU_MIN, DU_MAX = _COLUMNS
        N, speed_T = self._N, max(abs(v), self._v_floor) * self._T
        vT = math.copysign(speed_T, v)
        horizon = self._horizon(s, speed_T, N)
        r, d, w = horizon[0]
        x, y, theta = state
        ex, ey = x - (r[X_REF] + w * d[X_REF]), y - (r[Y_REF] + w * d[Y_REF])
        et = math.remainder(theta - (r[THETA_REF] + w * d[THETA_REF]), _TWO_PI)
        ax, ay, be, cxs, cys, lb, ub, phi_ref = [], [], [], [], [], [], [], []
        cx = cy = 0.0
        for r, d, w in horizon:
            b_t = vT * (r[JP_T] + w * d[JP_T])
            cx += vT * (r[JT_X] + w * d[JT_X])  # Abar: products of A_j add up their third columns
            cy += vT * (r[JT_Y] + w * d[JT_Y])
            ax.append(vT * (r[JP_X] + w * d[JP_X]) - cx * b_t)  # Bbar[j, l] = B_l + (c_j - c_l) b_t,l, l <= j
            ay.append(vT * (r[JP_Y] + w * d[JP_Y]) - cy * b_t)
            be.append(b_t)
            cxs.append(cx)
            cys.append(cy)
            phi_ref.append(r[PHI_REF] + w * d[PHI_REF])
            lb.append(r[DU_MIN] + w * d[DU_MIN])
            ub.append(r[DU_MAX] + w * d[DU_MAX])
        wx, wy, W0x, W0y, W0t = self._wx, self._wy, self._W0x, self._W0y, self._W0t
        Px, Py, Q, f = [0.0] * N, [0.0] * N, [0.0] * N, [0.0] * N
        s1x = s2x = s1y = s2y = 0.0
        for m in range(N - 1, -1, -1):  # suffix sums over the steps j >= m of w c and w c^2
            t = wx[m] * cxs[m]
            s1x += t
            s2x += t * cxs[m]
            t = wy[m] * cys[m]
            s1y += t
            s2y += t * cys[m]
            a_x, a_y, b = ax[m], ay[m], be[m]
            s2 = s2x + s2y + W0t[m]
            Px[m] = a_x * W0x[m] + b * s1x
            Py[m] = a_y * W0y[m] + b * s1y
            Q[m] = a_x * s1x + a_y * s1y + b * s2
            f[m] = a_x * (ex * W0x[m] + et * s1x) + a_y * (ey * W0y[m] + et * s1y) + b * (ex * s1x + ey * s1y + et * s2)
        H = [ax[l] * Px[m] + ay[l] * Py[m] + be[l] * Q[m] + r1 for l, m, r1 in self._pairs]
        if self._rate is not None:
            lb, ub = self._rate_bounds(lb, ub, phi_ref)
        self._last = (ex, ey, et, cxs, cys, ax, ay, be)
        return H, f, lb, ub, phi_ref

    def _setup_lagged(self):
        """The constant parts of the augmented prediction: the wheels' angle over the horizon is
        phi~(j) = alpha^j phi~(0) + sum_l G[j, l] u~(l), alpha = 1 - T / tau (Euler lag)."""
        mpc, N = self.mpc, self.mpc.horizon
        a = self._lag = mpc.sampling_period_s / mpc.actuator.time_constant_s
        alpha = 1.0 - a
        j, l = np.arange(N + 1)[:, None], np.arange(N)[None, :]
        G = np.where(l < j, a * alpha ** np.maximum(j - 1 - l, 0), 0.0)  # (N + 1, N), j = 0..N
        power = alpha ** np.arange(N + 1)
        self._G_free = np.column_stack([G[:N], power[:N]])  # last column: the response to phi~(0)
        self._G1_free = np.column_stack([G[1:], power[1:]])
        self._lower = np.tri(N)
        # weights over X stacked by component (ex at k+1..k+N, then ey, etheta, phi~), divided by R
        self._qw = np.concatenate([mpc.weight_base ** np.arange(N) * q / mpc.r for q in (*mpc.q_diag, mpc.q_phi)])
        self._eye = np.eye(N)

    def _build_lagged(self, state, s, v, phi_actual):
        """`_build` for the state augmented with the steering angle.

        U is the deviation from u_ref(j) = phi_ref(j) + (phi_ref(j+1) - phi_ref(j)) tau / T, the
        command under which the Euler lag keeps the wheels on phi_ref (so the prediction has no
        affine term); the bounds on the command are those of `_build`, shifted by phi_ref - u_ref.
        Returns u_ref where `_build` returns phi_ref. The reference is read on floats as in
        `_build` (`_horizon`, one point more); M = [Bbar | Abar x~(k)] is built with numpy from the structure of A_j, and
        M' Qbar M holds H and f."""
        X_REF, Y_REF, THETA_REF, PHI_REF, JT_X, JT_Y, JP_X, JP_Y, JP_T, DU_MIN, DU_MAX = _COLUMNS
        N, speed_T = self._N, max(abs(v), self._v_floor) * self._T
        vT = math.copysign(speed_T, v)
        inv_a = 1.0 / self._lag
        x, y, theta = state
        cols, phi_ref, lb, ub, u_ref = [], [], [], [], []
        cx = cy = ex = ey = et = 0.0
        for j, (r, d, w) in enumerate(self._horizon(s, speed_T, N + 1)):
            phi_ref.append(r[PHI_REF] + w * d[PHI_REF])
            if j == 0:
                ex, ey = x - (r[X_REF] + w * d[X_REF]), y - (r[Y_REF] + w * d[Y_REF])
                et = math.remainder(theta - (r[THETA_REF] + w * d[THETA_REF]), _TWO_PI)
            else:
                lead = (phi_ref[j] - phi_ref[j - 1]) * inv_a
                u_ref.append(phi_ref[j - 1] + lead)
                lb.append(lb_j - lead)
                ub.append(ub_j - lead)
            if j == N:
                break
            lb_j, ub_j = r[DU_MIN] + w * d[DU_MIN], r[DU_MAX] + w * d[DU_MAX]
            b_t = vT * (r[JP_T] + w * d[JP_T])
            cx += vT * (r[JT_X] + w * d[JT_X])  # c_j: sums of the third columns of A_0..A_j (Eq. 14)
            cy += vT * (r[JT_Y] + w * d[JT_Y])
            # Bbar3[j, l] = B_l + (c_j - c_l) b_t,l (l <= j) for the wheels' angle as the input;
            # the free response of the 3 states is x~(k) + c_j etheta
            cols.append((vT * (r[JP_X] + w * d[JP_X]) - cx * b_t, vT * (r[JP_Y] + w * d[JP_Y]) - cy * b_t, 0.0,
                         cx, cy, 1.0, b_t, ex + cx * et, ey + cy * et, et))
        phi0 = phi_actual if phi_actual is not None else self.phi_prev if self.phi_prev is not None else phi_ref[0]
        dphi0 = phi0 - phi_ref[0]
        c = np.array(cols).T
        P = self._lower * (c[0:3, None, :] + c[3:6, :, None] * c[6])  # (3, N, N)
        M = np.concatenate([(P @ self._G_free).reshape(3 * N, N + 1), self._G1_free])
        M[:, N] *= dphi0
        M[:3 * N, N] += c[7:10].ravel()
        K = M.T @ (self._qw[:, None] * M)  # divided by 2R as in `_build`
        H = K[:N, :N] + self._eye
        if self._rate is not None:
            lb, ub = self._rate_bounds(lb, ub, u_ref)
        self._last = (c, (ex, ey, et, dphi0), H, phi_ref[:N])
        return H.ravel()[self._qp.triu_flat].tolist(), K[:N, N].tolist(), lb, ub, u_ref

    def _rate_bounds(self, lb, ub, phi_ref):
        rT = self._rate * self._T
        prev = phi_ref[0] if self.phi_prev is None else self.phi_prev
        steps = [phi_ref[0] - prev] + [b - a for a, b in zip(phi_ref, phi_ref[1:])]
        return lb + [-rT - d for d in steps], ub + [rT - d for d in steps]

    def step(self, state, s: float, v: float, phi_actual: float | None = None) -> float:
        """The steering phi (rad) to command over the next period; v < 0 drives in reverse (on a
        reference built with gear -1). A non-finite state, progress or speed raises ControlError."""
        x, y, theta = state
        if not math.isfinite(x + y + theta + s + v):  # one check: NaN or inf in any of them
            raise ControlError(f"non-finite state (x, y, theta) = ({x!r}, {y!r}, {theta!r}), s = {s!r}, v = {v!r}")
        if abs(v) < self.mpc.min_speed_mps:
            if self.phi_prev is None:
                phi_ref = float(np.interp(s, self.reference.s, self.reference.phi_ref))
                self.phi_prev = min(max(phi_ref, -self.u_max), self.u_max)
            return self.phi_prev
        if self._actuator is None:
            H, f, lb, ub, phi_ref = self._build(state, s, v)
        else:
            H, f, lb, ub, phi_ref = self._build_lagged(state, s, v, phi_actual)
        status, u0 = self._qp.solve(H, f, lb, ub)
        self.solves += 1
        self.last_status = status
        if status == _SOLVED:
            phi = phi_ref[0] + min(max(float(u0), lb[0]), ub[0])
        else:
            self.failed_solves += 1
            if self.strict:
                what = "refused the update" if status is None else f"returned status {status}"
                raise ControlError(f"OSQP {what} at s = {s:.2f} m")
            phi = min(max(phi_ref[0], -self.u_max), self.u_max)
            if self._rate is not None and self.phi_prev is not None:
                rT = self._rate * self._T
                phi = min(max(phi, self.phi_prev - rT), self.phi_prev + rT)
        self.phi_prev = phi
        return phi

    def qp(self, state, s: float, v: float, phi_actual: float | None = None) -> QpData:
        """This step's QP as plain arrays (for tests and inspection); solves nothing."""
        scale = 2.0 * self.mpc.r
        if self._actuator is not None:
            _, f, lb, ub, u_ref = self._build_lagged(state, s, v, phi_actual)
            c, x0, H, phi_ref = self._last
            A3 = np.tile(np.eye(3), (self._N, 1, 1))
            A3[:, 0, 2], A3[:, 1, 2] = np.diff(c[3], prepend=0.0), np.diff(c[4], prepend=0.0)
            A, B = actuator_jacobians(A3, (c[0:3] + c[3:6] * c[6]).T, self._T, self._actuator.time_constant_s)
            return QpData(scale * H, scale * np.array(f), self._C.copy(), np.array(lb), np.array(ub),
                          A, B, np.array(x0), np.array(phi_ref), np.array(u_ref))
        H_upper, f, lb, ub, phi_ref = self._build(state, s, v)
        ex, ey, et, cxs, cys, ax, ay, be = (np.array(a) for a in self._last)
        N = self._N
        H = np.zeros((N, N))
        for (l, m, _), h in zip(self._pairs, H_upper):
            H[l, m] = H[m, l] = scale * h
        A = np.tile(np.eye(3), (N, 1, 1))
        A[:, 0, 2], A[:, 1, 2] = np.diff(cxs, prepend=0.0), np.diff(cys, prepend=0.0)
        B = np.column_stack([ax + cxs * be, ay + cys * be, be])
        return QpData(H, scale * np.array(f), self._C.copy(), np.array(lb), np.array(ub), A, B,
                      np.array([ex, ey, et]), np.array(phi_ref))

    def reset(self) -> None:
        """Forget the held steering and counters (e.g. before a new run on the same path)."""
        self.phi_prev = None
        self.failed_solves = 0
        self.solves = 0
        self.last_status = None

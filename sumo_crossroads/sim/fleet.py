"""Many MPC egos in one simulation, stepped as one batch: `EgoFleet.step()` once per SUMO step.

Each ego is an `EgoVehicle` (the single-ego API): its departure, arrival, safe speed and stuck
detection are its own (`EgoVehicle.prepare_step`), and it is placed with moveToXY as one ego is.
What the fleet batches is the driving in between: the MPC drivers that can be stacked (one
forward piece, no actuator model, no steering-rate limit) have their reference lookup,
linearisation and condensing computed with numpy over all egos at once, the QP of all of them
solved at once where its unconstrained minimum lies within the steering bounds (then it is the
QP's solution), by the ego's own OSQP solver otherwise, and the plant integrated over all egos
at once. Other drivers step one by one. Egos are SUMO vehicles placed by moveToXY, so every
ego's safety queries (leaders, foes on junction lanes, lane-change gaps) see the other egos as
they see any vehicle.
"""

from __future__ import annotations

import heapq
import math
import operator
from collections.abc import Callable

import numpy as np

from ..control.mpc import _SOLVED
from ..control.vehicle import PaperModel
from ..errors import CrossroadsError, SimulationError
from .driver import MpcDriver
from .ego import EgoState, EgoVehicle
from .sumo import traci_errors

_TWO_PI = 2.0 * math.pi
# fewer stackable drivers than this step alone: a batched step cost about 250 us plus 4-7 us an ego, a driver
# alone 35-40 us (CPU time of _MpcBatch._drive_group and of MpcDriver.step on 1-100 of bench_fleet's egos)
BATCH_MIN = 8
_SOLVED_TOL = 1e-12  # the unconstrained minimum may lie this far outside a bound (rounding)
_WIDTH = 24  # stacked row: MpcController.table (11), table_diff (11), the path's heading psi and kappa
_NEWTON_STEPS = 3
_STATE = operator.attrgetter("x", "y", "theta", "s", "phi")


class EgoFleet:
    """The egos of one running simulation `sim`. `add(ego)` takes an EgoVehicle already added to
    SUMO; `add_at(depart_s, veh_id, make)` calls `make()` (which returns a new EgoVehicle) at the
    first step at or after SUMO time depart_s, and records a CrossroadsError it raises in
    `refused` (veh_id -> message) instead. Call `step()` once after every `sim.simulationStep()`;
    it returns the number of egos still driving or waiting to be added.

    `egos` lists every ego added (in order), `active` those not yet arrived or ended. `batched`
    False steps every driver alone (the reference the batch is checked against); groups of
    fewer than `batch_min` stackable drivers step alone too, so a fleet of one ego drives
    exactly as EgoVehicle.step()."""

    def __init__(self, sim, *, batched: bool = True, batch_min: int = BATCH_MIN):
        self.sim = sim
        self.batched = batched
        self.batch_min = batch_min
        self.egos: list[EgoVehicle] = []
        self.active: list[EgoVehicle] = []
        self.refused: dict[str, str] = {}
        self._pending: list[tuple[float, int, str, Callable[[], EgoVehicle]]] = []
        self._errors = traci_errors(sim)
        self._batch = _MpcBatch()
        self._view = _StepView(sim)

    def __len__(self) -> int:
        return len(self.egos)

    def add(self, ego: EgoVehicle) -> EgoVehicle:
        if ego.sim is not self.sim:
            raise ValueError(f"ego {ego.veh_id!r} belongs to another simulation")
        self.egos.append(ego)
        self.active.append(ego)
        ego.sim = ego.safety.sim = self._view  # SUMO's answers shared within each step
        return ego

    def add_at(self, depart_s: float, veh_id: str, make: Callable[[], EgoVehicle]) -> None:
        if not math.isfinite(depart_s):
            raise ValueError(f"depart time of {veh_id!r} must be finite, got {depart_s!r}")
        heapq.heappush(self._pending, (float(depart_s), len(self._pending) + len(self.egos), veh_id, make))

    @property
    def pending(self) -> int:
        """Egos waiting for their depart time."""
        return len(self._pending)

    def add_due(self) -> None:
        """Add the egos whose depart time has come (step() does this after stepping)."""
        self._add_due(self.sim.simulation.getTime())

    def end(self, ego: EgoVehicle) -> None:
        """Take `ego` out of the fleet and out of SUMO (its time is up); it counts as not arrived."""
        if ego in self.active:
            self.active.remove(ego)
            try:
                self.sim.vehicle.remove(ego.veh_id)
            except self._errors:
                pass  # SUMO has already removed it

    def _add_due(self, t: float) -> None:
        while self._pending and self._pending[0][0] <= t + 1e-6:
            _depart, _seq, veh_id, make = heapq.heappop(self._pending)
            try:
                self.add(make())
            except (CrossroadsError, ValueError) as exc:
                self.refused[veh_id] = str(exc)

    def step(self) -> int:
        """Advance every ego by one simulation step (egos already stepped in it are left alone);
        add the egos due. Returns the number still driving or waiting."""
        sim = self.sim
        try:
            t = sim.simulation.getTime()
        except self._errors as exc:
            raise SimulationError(f"SUMO connection lost stepping the fleet: {exc}") from None
        driving: list[EgoVehicle] = []
        still: list[EgoVehicle] = []
        # SUMO's removals before any query of this step: the egos ended in the last one, then the
        # arrivals (a removal after queries of the same step has crashed libsumo 1.28 in its next
        # step: a vehicle removed after the lanes cached their leaders)
        self._view.remove_queued()
        for ego in self.active:
            if ego.departed and not ego.arrived and ego._t_placed != t and ego.state.s >= ego._s_arrive:
                try:
                    ego.prepare_step(t)
                except self._errors as exc:
                    ego.handle_error(exc, t)
                if ego.arrived:
                    ego.t_arrived = t
        self._view.begin()
        try:
            self._prepare(t, driving, still)
        finally:
            self._view.close()
        self.active = still
        if driving:
            if self.batched:
                self._batch.drive(driving, self.batch_min)
            else:
                for ego in driving:
                    ego.state = ego.driver.step(ego.state, ego.v, ego.dt)
            for ego in driving:  # placements back to back
                try:
                    ego._place(ego.state, t)
                except self._errors as exc:
                    if not ego.handle_error(exc, t):
                        self.active.remove(ego)
        self._add_due(t)  # added now, SUMO inserts them in its next step
        return len(self.active) + len(self._pending)

    def _prepare(self, t: float, driving: list, still: list) -> None:
        """Each active ego's prepare_step: `driving` gets those whose drivers step now, `still`
        those still in the fleet after it."""
        for ego in self.active:
            if ego.arrived:
                continue
            if ego._t_placed == t:
                still.append(ego)
                continue
            try:
                done = ego.prepare_step(t)
            except self._errors as exc:
                done = ego.handle_error(exc, t)
            if done is None:
                driving.append(ego)
                still.append(ego)
            elif done:
                still.append(ego)
            elif ego.arrived:
                ego.t_arrived = t


# getters whose answers the egos' safety layers share within a step (SUMO's state does not change
# between two simulation steps: the egos' placements take effect in the next one)
_VEHICLE_GETTERS = ("getSpeed", "getLanePosition", "getLength", "getDecel", "getMinGap", "getLaneID",
                    "getLateralLanePosition", "getWidth")
_LANE_GETTERS = ("getLastStepVehicleIDs", "getLastStepVehicleNumber", "getLinks", "getLength", "getWidth")
_SIMULATION_GETTERS = ("getDepartedIDList", "getArrivedIDList")
_MISSING = object()


class _Domain:
    """A TraCI domain (vehicle, lane, simulation) whose getters in `cached` answer from a cache
    while the view is open; everything else goes straight to SUMO."""

    def __init__(self, view: _StepView, domain, cached: tuple[str, ...]):
        self._domain = domain
        for name in cached:
            setattr(self, name, self._memo(view, getattr(domain, name)))

    @staticmethod
    def _memo(view, real):
        cache = view._caches.setdefault(id(real), {})
        lookup = cache.get

        def get(*args):
            if not view.open:
                return real(*args)
            value = lookup(args, _MISSING)
            if value is _MISSING:
                value = cache[args] = real(*args)
            return value

        return get

    def __getattr__(self, name):  # not cached: SUMO's own, bound here once
        value = getattr(self._domain, name)
        setattr(self, name, value)
        return value


class _StepView:
    """The simulation as the fleet's egos see it while the fleet prepares their step: the getters
    many egos ask (a foe's speed and lane position, a lane's vehicles, the departed list) are
    asked once, and a removal asked meanwhile (an ego ended as stuck) waits for
    `remove_queued()`, which the fleet calls at the start of its next step, before any query."""

    def __init__(self, sim):
        self._sim = sim
        self._caches: dict[int, dict] = {}
        self.open = False
        self._removals: list[tuple] = []
        self.vehicle = _Domain(self, sim.vehicle, _VEHICLE_GETTERS)
        self.vehicle.remove = self._remove
        self.lane = _Domain(self, sim.lane, _LANE_GETTERS)
        self.simulation = _Domain(self, sim.simulation, _SIMULATION_GETTERS)

    def _remove(self, *args):
        if self.open:
            self._removals.append(args)
        else:
            self._sim.vehicle.remove(*args)

    def begin(self) -> None:
        self.open = True

    def close(self) -> None:
        """End the shared view: forget the answers (the removals asked meanwhile wait for
        `remove_queued`)."""
        self.open = False
        for cache in self._caches.values():
            cache.clear()

    def remove_queued(self) -> None:
        """Carry out the removals asked while the view was open."""
        removals, self._removals = self._removals, []
        for args in removals:
            try:
                self._sim.vehicle.remove(*args)
            except traci_errors(self._sim):
                pass  # SUMO removed it meanwhile

    def __getattr__(self, name):
        return getattr(self._sim, name)


def _stackable(driver) -> bool:
    """A driver whose periods the batch can compute: an MpcDriver on one forward piece, without
    an actuator (plant or MPC) and without a steering-rate limit, on the paper's model."""
    if type(driver) is not MpcDriver or len(driver.pieces) != 1 or driver.pieces[0][1] != 1:
        return False
    if driver.actuator is not None:
        return False
    c = driver.controllers[0]
    return c._actuator is None and c._rate is None and isinstance(c.model, PaperModel)


class _MpcBatch:
    """The stacked MPC periods of many MpcDrivers (see the module doc). Each driver's reference
    table (MpcController.table and table_diff) is copied once into one growing array; a period
    gathers the N horizon rows of every ego from it with one index."""

    def __init__(self):
        self._rows = np.empty((0, _WIDTH))  # the rows of every stacked driver
        self._used = 0
        # id(driver) -> (driver, its controller, row offset, inv_ds, max_pos, ds, group key or None)
        self._slot: dict[int, tuple] = {}
        self._const: dict[tuple, tuple] = {}  # group key -> its weights and index patterns

    def _classify(self, driver) -> tuple:
        """The driver's slot: its rows copied into the stack when it is stackable."""
        if not _stackable(driver):
            slot = (driver, getattr(driver, "controllers", (None,))[0], 0, 0.0, 0.0, 0.0, None, 0.0)
            self._slot[id(driver)] = slot
            return slot
        c = driver.controllers[0]
        ref = c.reference
        n = c.table.shape[0]
        need = self._used + n
        if need > self._rows.shape[0]:
            grown = np.empty((max(need, 2 * self._rows.shape[0], 1 << 16), _WIDTH))
            grown[:self._used] = self._rows[:self._used]
            self._rows = grown
        rows = self._rows[self._used:need]
        rows[:, :11], rows[:, 11:22], rows[:, 22], rows[:, 23] = c.table, c.table_diff, ref.psi, ref.kappa
        m = c.mpc
        key = (m.horizon, m.sampling_period_s, m.prediction_speed_floor_mps, m.min_speed_mps, m.q_diag, m.r,
               m.weight_base, c.model.wheelbase_m, driver.periods_per_step)
        slot = (driver, c, self._used, c._inv_ds, c._max_pos, ref.ds, key, driver.length)
        self._used = need
        self._slot[id(driver)] = slot
        return slot

    def forget(self, driver) -> None:
        """Drop a driver that drives no more (its rows stay in the stack)."""
        self._slot.pop(id(driver), None)

    def drive(self, egos: list[EgoVehicle], batch_min: int = 1) -> None:
        """Step the drivers of `egos` by one simulation step each (ego.state updated); groups of
        fewer than `batch_min` stackable drivers step alone."""
        alone = []
        groups: dict[tuple, tuple[list, list]] = {}
        for ego in egos:
            d = ego.driver
            if getattr(d, "_step_length", ego.dt) != ego.dt:
                d.set_step_length(ego.dt)  # may rebuild its controllers: classified anew below
            slot = self._slot.get(id(d))
            if slot is None or slot[0] is not d or slot[1] is not d.controllers[0]:
                slot = self._classify(d)
            if slot[6] is None:
                alone.append(ego)
            else:
                group = groups.setdefault(slot[6], ([], []))
                group[0].append(ego)
                group[1].append(slot)
        for group, slots in groups.values():
            if len(group) >= batch_min:
                self._drive_group(group, slots)
            else:
                alone += group
        for ego in alone:
            ego.state = ego.driver.step(ego.state, ego.v, ego.dt)

    def _drive_group(self, egos: list[EgoVehicle], slots: list[tuple]) -> None:
        drivers = [e.driver for e in egos]
        c0 = slots[0][1]
        mpc, N = c0.mpc, c0._N
        T = mpc.sampling_period_s
        E = len(egos)
        cols = list(zip(*slots))
        offset = np.array(cols[2], dtype=np.intp)
        inv_ds, max_pos, ds, length = np.array(cols[3]), np.array(cols[4]), np.array(cols[5]), np.array(cols[7])
        last_row = offset + np.rint(max_pos).astype(np.intp)
        v = np.array([e.v for e in egos])
        x, y, theta, s, phi = np.array([_STATE(e.state) for e in egos]).T.copy()
        moving = np.ones(E, dtype=bool)  # False once the end of the path is reached within the step
        const = self._const.get(slots[0][6])
        if const is None:  # the weights and index patterns of the group's controllers
            const = self._const[slots[0][6]] = (
                np.array(c0._wx), np.array(c0._wy), np.array(c0._W0x), np.array(c0._W0y), np.array(c0._W0t),
                np.triu(np.ones((N, N), dtype=bool)), np.array([l for l, _m, _ in c0._pairs], dtype=np.intp),
                np.array([m for _l, m, _ in c0._pairs], dtype=np.intp), np.eye(N))
        wx, wy, W0x, W0y, W0t, upper, csc_rows, csc_cols, eye = const
        wheelbase = c0.model.wheelbase_m
        slow = np.abs(v) < mpc.min_speed_mps
        rate_max = np.zeros(E)
        solved = np.zeros(E, dtype=bool)
        for _ in range(drivers[0].periods_per_step):
            # 1. the reference over the horizon, max(|v|, floor) T apart (MpcController._build)
            speed_T = np.maximum(np.abs(v), mpc.prediction_speed_floor_mps) * T
            p0 = np.where(s > 0.0, np.minimum(s * inv_ds, max_pos), 0.0)
            steps = np.empty((E, N))
            steps[:, 0] = p0
            steps[:, 1:] = (speed_T * inv_ds)[:, None]
            pos = np.minimum(np.cumsum(steps, axis=1), max_pos[:, None])
            i = pos.astype(np.intp)
            w = (pos - i)[:, :, None]
            rows = self._rows[offset[:, None] + i]  # (E, N, width)
            ref = rows[:, :, :11] + w * rows[:, :, 11:22]
            # 2. linearisation and condensing in closed form (A_j: identity plus a third column)
            ex, ey = x - ref[:, 0, 0], y - ref[:, 0, 1]
            et = theta - ref[:, 0, 2]
            et = et - _TWO_PI * np.round(et / _TWO_PI)
            vT = speed_T[:, None]  # forward pieces only
            b_t = vT * ref[:, :, 8]
            cx = np.cumsum(vT * ref[:, :, 4], axis=1)
            cy = np.cumsum(vT * ref[:, :, 5], axis=1)
            ax = vT * ref[:, :, 6] - cx * b_t
            ay = vT * ref[:, :, 7] - cy * b_t
            phi_ref, lb, ub = ref[:, :, 3], ref[:, :, 9], ref[:, :, 10]
            wcx, wcy = wx * cx, wy * cy
            s1x = np.cumsum(wcx[:, ::-1], axis=1)[:, ::-1]  # suffix sums over the steps j >= m
            s2x = np.cumsum((wcx * cx)[:, ::-1], axis=1)[:, ::-1]
            s1y = np.cumsum(wcy[:, ::-1], axis=1)[:, ::-1]
            s2y = np.cumsum((wcy * cy)[:, ::-1], axis=1)[:, ::-1]
            s2 = s2x + s2y + W0t
            Px = ax * W0x + b_t * s1x
            Py = ay * W0y + b_t * s1y
            Q = ax * s1x + ay * s1y + b_t * s2
            exc, eyc, etc = ex[:, None], ey[:, None], et[:, None]
            f = (ax * (exc * W0x + etc * s1x) + ay * (eyc * W0y + etc * s1y)
                 + b_t * (exc * s1x + eyc * s1y + etc * s2))
            # H[l, m] = a_x,l Px_m + a_y,l Py_m + b_l Q_m + delta_lm for l <= m (Rbar = I after / 2R)
            H = ax[:, :, None] * Px[:, None, :] + ay[:, :, None] * Py[:, None, :] + b_t[:, :, None] * Q[:, None, :] + eye
            H = np.where(upper, H, np.swapaxes(H, 1, 2))
            # 3. the QP min 1/2 U'HU + f'U, lb <= U <= ub: its unconstrained minimum where that is feasible
            U = -np.linalg.solve(H, f[:, :, None])[:, :, 0]
            inside = np.all((U >= lb - _SOLVED_TOL) & (U <= ub + _SOLVED_TOL), axis=1) & ~slow
            solved |= inside
            phi_new = phi_ref[:, 0] + np.minimum(np.maximum(U[:, 0], lb[:, 0]), ub[:, 0])
            for k in np.flatnonzero(~inside & moving):
                ctl = drivers[k].controllers[0]
                if slow[k]:  # below the MPC's minimum speed: the held steering (MpcController.step)
                    phi_new[k] = ctl.step((x[k], y[k], theta[k]), s[k], v[k])
                else:  # a bound is active: the ego's own OSQP solver
                    phi_new[k] = self._osqp(ctl, H[k][csc_rows, csc_cols], f[k], lb[k], ub[k], phi_ref[k, 0], s[k])
            # 4. the plant: RK4 of Eq. 8 over T with the steering held (theta' is constant)
            phi_new = np.where(moving, phi_new, phi)
            vm = np.where(moving, v, 0.0)
            k_th = 2.0 * vm / wheelbase * np.sin(phi_new)
            c6 = T / 6.0
            a1, a2, a4 = theta + phi_new, theta + 0.5 * T * k_th + phi_new, theta + T * k_th + phi_new
            x = x + c6 * vm * (np.cos(a1) + 4.0 * np.cos(a2) + np.cos(a4))
            y = y + c6 * vm * (np.sin(a1) + 4.0 * np.sin(a2) + np.sin(a4))
            theta = theta + T * k_th
            # 5. progress: the projection onto the path, Newton on its local arc at the dense samples
            s = np.where(moving, self._project(x, y, s + vm * T, offset, last_row, ds), s)
            rate_max = np.maximum(rate_max, np.abs(phi_new - phi) / T)
            phi = phi_new
            moving &= s < length - 1e-9
        for ego, d, xk, yk, thk, sk, p, rate, ok in zip(egos, drivers, x.tolist(), y.tolist(), theta.tolist(),
                                                        s.tolist(), phi.tolist(), rate_max.tolist(), solved.tolist()):
            if rate > d.max_steering_rate_rad_s:
                d.max_steering_rate_rad_s = rate
            d._phi_last = p
            d.speed_mps = ego.v
            if ok:
                ctl = d.controllers[0]
                ctl.phi_prev = p
                ctl.solves += 1
                ctl.last_status = _SOLVED
            ego.state = EgoState(xk, yk, thk, sk, p)

    def _project(self, px, py, s, offset, last_row, ds):
        """Arc length of the nearest path point to (px, py) near s: Newton steps on the arc through
        the nearest reference sample (pose psi, curvature kappa; ds apart: the second-order
        expansion is exact to ~kappa' ds^3 / 48, below 1e-6 m)."""
        R = self._rows
        for _ in range(_NEWTON_STEPS):
            i = np.clip(offset + np.rint(s / ds).astype(np.intp), offset, last_row)
            r = R[i]
            h = s - (i - offset) * ds
            psi = r[:, 22]
            kap = r[:, 23]
            c, sn = np.cos(psi), np.sin(psi)
            # the arc from sample i: P(s) = P_i + h t - h^2 / 2 kappa n; tangent turned by h kappa
            qx = r[:, 0] + h * c - 0.5 * h * h * kap * sn
            qy = r[:, 1] + h * sn + 0.5 * h * h * kap * c
            th = psi + h * kap
            tc, ts = np.cos(th), np.sin(th)
            ex, ey = px - qx, py - qy
            along, off = tc * ex + ts * ey, -ts * ex + tc * ey
            s = s + along / np.maximum(1.0 - kap * off, 0.05)
        return s

    @staticmethod
    def _osqp(ctl, h_upper, f, lb, ub, phi_ref0, s) -> float:
        """The QP of one ego by its own OSQP solver (a bound active); MpcController.step's result."""
        from ..control.mpc import ControlError

        lb_l, ub_l = lb.tolist(), ub.tolist()
        status, u0 = ctl._qp.solve(h_upper.tolist(), f.tolist(), lb_l, ub_l)
        ctl.solves += 1
        ctl.last_status = status
        if status == _SOLVED:
            phi = phi_ref0 + min(max(float(u0), lb_l[0]), ub_l[0])
        else:
            ctl.failed_solves += 1
            if ctl.strict:
                what = "refused the update" if status is None else f"returned status {status}"
                raise ControlError(f"OSQP {what} at s = {s:.2f} m")
            phi = min(max(phi_ref0, -ctl.u_max), ctl.u_max)
        ctl.phi_prev = phi
        return phi


"""The ego's longitudinal speed each step from SUMO's own knowledge: the leader (getLeader +
getFollowSpeed), traffic lights (getNextTLS + getStopSpeed) and right of way at the next junction
(getNextLinks: a link without priority yields to the incoming lanes lane.getFoes names)."""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from ..geometry.polyline import densified, project_to_polyline
from .contact import distance_to_bodies
from .sumo import internal_lane_junction

_STOP_STATES = frozenset("rRu")  # red, red-yellow
_YELLOW_STATES = frozenset("yY")
_HOLD_STATES = _STOP_STATES | _YELLOW_STATES  # a stop-or-go decision at a light holds through these
_GREEN_START_S = 1.0  # a multi-point turn longer than the green sets off within this of its start, seen red before [s]
# the ego stops this far before a light's or a yield's line: stopping exactly at it, SUMO mapped its
# front a few millimetres over onto the junction's internal lane, where it names no light (the ego
# crossed on red) and the ego is committed (it went on into the foe it had been yielding to)
LINE_STOP_BACK_M = 0.3
_LINE_STOP_MIN_M = 0.05  # nearer than LINE_STOP_BACK_M to a yield's line the ego stops this far before it
_LANE_CHANGE_OFFSET_M = 0.3  # lateral offset from the lane centre that means a lane change
# waiting for its gap the ego stops up to this far past a lane change's start, where its path is
# still within a few centimetres of its lane's centre (the body within about 0.1 m): a blocker that
# turns up just before the start then takes normal braking, not an emergency stop (SUMO's
# "emergency braking" warnings, about four a run on Fig. 1 among 150-300 vehicles)
_LANE_CHANGE_STOP_INTO_M = 1.5
_LANE_CHANGE_COMMIT_M = _LANE_CHANGE_STOP_INTO_M + 0.3  # past its start by this much a lane change is under way: no more waiting
_LANE_CHANGE_GAP_M = 3.0  # room kept free on a target lane the ego has not reached yet
# below this speed the ego brakes for a lane change's gap at its decel, not at once: where the gap
# came and went (a creeping queue's follower's secure gap grows with its speed) after the ego had
# set off from its stop, it overshoots by a few centimetres instead of an emergency stop
_LANE_CHANGE_CREEP_MPS = 1.0
_LANE_CHANGE_MARGIN_M = 1.0  # beyond SUMO's secure gaps to the target lane's follower and leader
_V_STOP = 1e-6  # m/s: slower than this is standing
_FOE_MARGIN_M = 3.0  # a prioritised vehicle this close to the line counts as due even at rest
_FOE_STANDING_MPS = 0.1  # a foe slower than this, facing a link with priority, is not coming
_TURNS = frozenset("lrLR")  # SUMO link directions of turns
# a left turn's internal waiting point: the ego waits this far before it (its body swings out
# beyond the internal lane it follows) [m]
WAITING_POINT_BACK_M = 1.0
# a multi-point turn through a junction yields (and stops for a light) this far beyond half the
# lane's width before the line: SUMO's map matching puts a front bumper within half a lane width
# of the turnaround's internal lane (its start is the line) onto it, internal lanes first on a
# tie, and there the ego is in the junction, committed to its turn [m]
TURN_STOP_MARGIN_M = 0.6
_TURN_AHEAD_SLACK_M = 2.0  # the lane track's entry to a junction and SUMO's line may differ this much [m]
_TURN_LOOK_M = 2.0  # a multi-point turn's foes are looked at this far before its braking distance [m]
# a vehicle standing this long on a crossing internal lane short of the ego's path, while the
# ego stands too, waits for the ego [s]
MUTUAL_WAIT_S = 10.0
_CLEAR_AHEAD_M = 10.0  # and clear of this much of the lane after the junction [m]
_OFF_LANE_M = 1.0  # how far the ego's path may run beside its internal lane (PlannerParams.max_via_deviation_m) [m]
_CROSS_MARGIN_M = 1.0  # kept beyond a crossing foe's half width when the ego's back clears its path [m]
_FOE_WIDTH_M = 2.0  # a crossing foe's width, for the stretch of the ego's path it occupies [m]
# waiting at a left turn's internal point the ego's body keeps this far from the centre lines of
# the foes it waits for there (their half width and 0.3 m) [m], looked at every _POINT_STEP_M
_POINT_CLEAR_M = 0.5 * _FOE_WIDTH_M + 0.3
_POINT_STEP_M = 0.1
TURN_CUSP_AFTER_M = 10.0  # a cusp this far past a junction's exit is a multi-point turn through it [m]
# an internal lane that SUMO makes no foe of the ego's, nearer to them than this, is taken for
# one that crosses them (two 1.8 m bodies on them, the ego up to 0.15 m nearer, touch) [m]
_NON_FOE_NEAR_M = 2.0
_NEAR_STEP_M = 0.5  # their centre lines are looked at every this far [m]
# and so is one whose centre line comes nearer than this to the ego's body along its own path
# through the junction (a foe's half width and 0.2 m), away from where it parts from or merges
# into the ego's lanes: the ego's front swings out beyond its internal lane in a turn [m]
_BODY_NEAR_M = 0.5 * _FOE_WIDTH_M + 0.2
_BODY_STEP_M = 0.25  # the body is looked at every this far along the path [m]
_SHARED_END_M = 0.5  # lanes whose ends are this near part from or merge into one another [m]
# a vehicle on the lane beside a turn's outside whose own link's centre line keeps this far from
# the ego's body through the junction (a foe's half width and 0.5 m: SUMO's sublane drivers sit
# off their lane's centre) does not meet the body's swing there [m]
_SIDE_CLEAR_M = 0.5 * _FOE_WIDTH_M + 0.5
# the lanes before a foe lane are looked along this far for vehicles coming to the junction [m]
_UPSTREAM_M = 150.0
_TURN_UPSTREAM_M = 600.0  # a multi-point turn's foes are looked for up to this far back [m]
_UPSTREAM_STEP_M = 50.0  # (in steps of this much) [m]
_SPEED_FACTOR_MAX = 1.3  # no vehicle drives faster than this times its lane's limit (SUMO's speedFactor)
# a vehicle SUMO does not make yield to the ego (LongitudinalSafety._foe_coming's `unaware`): taken
# at this share of its lanes' limit at least while it moves, and due until it can follow the ego
# at SUMO's secure gap (the default car's decel and reaction time)
_UNAWARE_SPEED_SHARE = 0.8
_UNAWARE_DECEL_MPS2 = 4.5
_UNAWARE_TAU_S = 1.0
# (net file, lane count) -> (LongitudinalSafety._incoming's table, each junction's internal lanes)
_INCOMING: dict[tuple, tuple[dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]] = {}
_JUNCTION_REENTRY_M = 30.0  # the front back in a junction within this much of leaving it: the same crossing [m]
_STRADDLE_MARGIN_M = 0.2  # lateral clearance kept to a vehicle beside that reaches over into the ego's lane
# getNextTLS is asked again only once the ego may have come within the lookahead of the first
# light beyond it: SUMO's distance along its lanes shrinks at most _TLS_SKIP_RATE times as fast as
# the path's progress (a path cuts a junction's corner), less _TLS_SKIP_MARGIN_M (the ego's lane
# position as moveToXY maps it), and at least every _TLS_SKIP_STEPS steps all the same
_TLS_SKIP_RATE = 2.0
_TLS_SKIP_MARGIN_M = 5.0
_TLS_SKIP_STEPS = 20
_REACH_MARGIN_M = 5.0  # LongitudinalSafety._reach_m's margin
_MAJOR_STATES = frozenset("GM")  # link states whose vehicles stop for nobody but their leader
_LAG_MIN_MPS = 3.0  # a foe slower than this is not taken to pass before the ego (`_passes_before`)
_LAG_SPEED_SHARE = 0.8  # it is taken to keep this share of its speed (or of its link's limit) at least
_LAG_LEADER_M = 10.0  # and to have no leader within this beyond where its back clears the ego's way [m]
_FOLLOWERS_MAX = 20  # a multi-point turn waits for this many of the vehicles following the ego at most
_FOLLOWER_LOOK_M = 100.0  # each within this behind the one before it [m]
_FOLLOWER_REACH_M = 10.0  # one this near the line (and the way it drives while the ego reverses) blocks the reverse [m]
_FOLLOWER_PASS_M = 15.0  # and it has passed with its back this far past the line [m]
_INSIDE_STOP_M = 1.0  # in a junction where no one yields to it, the ego stops this far short of a way it has not entered [m]
_INSIDE_WAIT_MIN_S = 2.0  # and takes the stop to last this long at least, for the ways it stands in [s]
_OVERHANG_MAX_M = 25.0  # no vehicle is longer: a lane's end farther than this beyond reach has no overhang within it


@dataclass(frozen=True)
class SpeedParams:
    """Set speed (the paper's constant 3 m/s) and the ego's longitudinal limits."""

    set_speed_mps: float = 3.0
    accel_mps2: float = 1.5
    decel_mps2: float = 3.0
    emergency_decel_mps2: float = 7.5
    min_gap_m: float = 2.5
    lookahead_m: float = 100.0
    yield_margin_s: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.set_speed_mps) and self.set_speed_mps >= 0):
            raise ValueError(f"set speed must be a finite number >= 0 m/s, got {self.set_speed_mps!r}")
        for name in ("accel_mps2", "decel_mps2", "emergency_decel_mps2", "lookahead_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"SpeedParams.{name} must be positive, got {getattr(self, name)!r}")
        if self.emergency_decel_mps2 < self.decel_mps2:
            raise ValueError("SpeedParams: emergency_decel_mps2 must be >= decel_mps2")
        if not (self.min_gap_m >= 0 and self.yield_margin_s >= 0):
            raise ValueError("SpeedParams: min_gap_m and yield_margin_s must be >= 0")


def turn_stop_back_m(lane_width_m: float) -> float:
    """How far before the line [m] a multi-point turn from a lane `lane_width_m` wide stops."""
    return 0.5 * lane_width_m + TURN_STOP_MARGIN_M


def _segment_hits(a: np.ndarray, b: np.ndarray, min_den: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the segments of polylines a (N x 2) and b (M x 2) intersect: the indices i of a's
    segments and j of b's, the parameter t along a's segment i and the cross product `den` of
    the two segments' vectors (|den| above min_den: not parallel)."""
    p, r = a[:-1], np.diff(a, axis=0)
    q, s = b[:-1], np.diff(b, axis=0)
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    rel = q[None, :, :] - p[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # (masked below: |den| <= min_den)
        t = (rel[..., 0] * s[None, :, 1] - rel[..., 1] * s[None, :, 0]) / den
        u = (rel[..., 0] * r[:, None, 1] - rel[..., 1] * r[:, None, 0]) / den
    hit = (np.abs(den) > min_den) & (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    i, j = np.nonzero(hit)
    return i, j, t[hit], den[hit]


def _polyline_length(line: np.ndarray) -> float:
    """The length of polyline `line` (N x 2; 0 with fewer than two points)."""
    return float(np.hypot(*np.diff(line, axis=0).T).sum()) if len(line) >= 2 else 0.0


def _band_crossings(line: np.ndarray, others: list[np.ndarray], half_width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(arc length along polyline `line` (N x 2) of each crossing of one of the polylines
    `others`, and the half width `half_width_m` across `line` there: divided by the sine of the
    crossing angle, at most doubled)."""
    seg = np.diff(line, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    arcs, across = [], []
    for other in others:
        if len(other) < 2:
            continue
        i, j, t, den = _segment_hits(line, other, 1e-9)
        if len(i):
            d = np.diff(other, axis=0)[j]
            sin = np.abs(den) / np.maximum(seg_len[i] * np.hypot(d[:, 0], d[:, 1]), 1e-9)
            arcs.append(starts[i] + t * seg_len[i])
            across.append(half_width_m / np.maximum(sin, 0.5))
    if not arcs:
        return np.empty(0), np.empty(0)
    return np.concatenate(arcs), np.concatenate(across)


def _last_crossing_m(line: np.ndarray, others: list[np.ndarray], half_width_m: float, margin_m: float) -> float:
    """How far along polyline `line` (N x 2) a body `half_width_m` wide either side of one of the
    polylines `others` is left behind: the last crossing's arc length, plus that half width
    across `line` (`_band_crossings`) and margin_m; -1 where none crosses."""
    arcs, across = _band_crossings(line, others, half_width_m)
    return float((arcs + across).max()) + margin_m if len(arcs) else -1.0


def _first_crossing_m(line: np.ndarray, others: list[np.ndarray], half_width_m: float, margin_m: float) -> float:
    """How far along polyline `line` (N x 2) a body `half_width_m` wide either side of one of the
    polylines `others` is first reached: the first crossing's arc length, less that half width
    across `line` (`_band_crossings`) and margin_m (0 at least); -1 where none crosses."""
    arcs, across = _band_crossings(line, others, half_width_m)
    return max(float((arcs - across).min()) - margin_m, 0.0) if len(arcs) else -1.0


def _polylines_cross(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether polylines a and b (N x 2, M x 2) cross (a segment of each intersects one of the
    other's, ends excluded: lanes that only meet where one ends and the other starts do not)."""
    i, _j, t, _den = _segment_hits(a, b, 1e-12)
    if not len(i):
        return False
    points = a[i] + t[:, None] * np.diff(a, axis=0)[i]
    ends = np.array([a[0], a[-1], b[0], b[-1]])
    return bool((np.hypot(*(points[:, None, :] - ends[None, :, :]).transpose(2, 0, 1)).min(axis=1) > 0.1).any())


def reach_m(v: float, accel: float, v_top: float, horizon: float) -> float:
    """The distance [m] covered in `horizon` s from speed v [m/s] accelerating at `accel` up to
    v_top and going on at it (at v throughout where v is at v_top already or above)."""
    if v >= v_top or accel <= 0.0:
        return v * horizon
    t_up = min((v_top - v) / accel, horizon)
    return v * t_up + 0.5 * accel * t_up * t_up + v_top * (horizon - t_up)


def _time_to_cover(d: float, v: float, accel: float, v_max: float) -> float:
    """Time to drive d metres from speed v accelerating at `accel` up to v_max."""
    if d <= 0:
        return 0.0
    v_max = max(v_max, 0.1)
    v = min(v, v_max)
    d_acc = (v_max * v_max - v * v) / (2.0 * accel)
    if d <= d_acc:
        return (math.sqrt(v * v + 2.0 * accel * d) - v) / accel
    return (v_max - v) / accel + (d - d_acc) / v_max


class LongitudinalSafety:
    """Chooses the ego's speed for the next step: `speed(v, dt)`.

    Never faster than the set speed or the acceleration limit allows, never into the leader
    (SUMO's car-following safe speed), stops at red (and at yellow when it can), and at a link
    without priority stops at the line while a vehicle on a prioritised incoming lane would reach
    the junction before the ego has crossed it (plus yield_margin_s). Inside a junction it does
    not stop for crossing traffic (committed); vehicles with priority then see it on the junction.
    """

    # False: every check asks SUMO every step (the reference the skips are tested against)
    skip_out_of_reach = True

    def __init__(self, sim, veh_id: str, params: SpeedParams = SpeedParams(), length_m: float = 4.5):
        self.sim = sim
        self.veh_id = veh_id
        self.params = params
        self.length_m = length_m
        # (lane, to_lane) -> the link's foes (_junction_foes); also ("point", via, to_lane) -> a
        # waiting point's link on, or None (_waiting_point)
        self._prio_lanes: dict[tuple, tuple | None] = {}
        self._lane_length: dict[str, float] = {}
        self._side_lanes: dict[tuple[str, str], tuple[str, ...]] = {}
        self._widths: dict[str, float] = {}  # vehicle widths (vType's, cached per vehicle)
        self._foe_terms: dict[str, tuple[float, float, float]] = {}  # vehicle -> accel, speed factor, max speed (_foe_reach)
        self._lane_widths: dict[str, float] = {}
        self._edge_lanes: dict[str, int] = {}  # lane -> the number of lanes of its edge
        self._next_lanes: dict[str, tuple[str, ...]] = {}  # lane -> the lanes its links lead to
        self._turns: tuple[tuple[float, float, str], ...] | None = None  # (turn_crossings)
        self._all_crossings: tuple[tuple[float, float, str], ...] | None = None  # (_crossings)
        self._incoming_lanes: dict[str, tuple[str, ...]] | None = None  # (_incoming)
        self._junction_lanes: dict[str, tuple[str, ...]] = {}  # junction -> its internal lanes (_incoming)
        self.reason = "cruise"  # what limited the last speed: cruise, leader, light, gap, yield
        self.foe = ""  # the vehicle behind the reason (leader, target-lane vehicle, foe), if any
        self.lane_track = None  # sim.lanes_along.LaneTrack of the path: lane-change targets ahead
        self.profile = None  # sim.speed_profile.SpeedProfile: the target speed v_target(s) along the path
        self.reverse_s: tuple[tuple[float, float], ...] = ()  # the path's reverse pieces (progress from, to)
        # s (array) -> the ego's body along its path there: centres (N x 2), headings [rad] (N)
        self.body_along = None
        self._s = 0.0  # the ego's progress at the last speed() call
        self.at: tuple[str, float] = ("", 0.0)  # and its SUMO lane and lane position then
        # while SUMO's picture of the ego is held before a multi-point turn's junction (sim.ego):
        # the lane and lane position it is really on (its lane track's), else None
        self.held_at: tuple[str, float] | None = None
        # the turn crossings (`turn_crossings`) during which that picture is held: the vehicles
        # following the ego stop behind it there and do not pass the ego in the junction
        self.held_turns: frozenset = frozenset()
        self._dt = 0.05  # and its step [s]
        self._track_i = 0  # the lane track's run at the last `_straddling_ahead` (index_at's hint)
        self._tls_far: tuple[float, int] | None = None  # (progress, steps) to ask getNextTLS again
        # (light, link index) -> whether the ego stops for its yellow and the red after it: decided
        # when it first sees the yellow (it can brake at its decel before the line), then held until
        # green or the light is passed. Decided anew each step, braking for the yellow had brought
        # the ego too close to stop by rounding; it went on and met the red, braked hard, crept over
        # the line and, inside the junction (where SUMO names no light), crossed on red.
        self._light_stop: dict[tuple[str, int], bool] = {}
        self._light_closed_at: dict[tuple[str, int], float] = {}  # when each light's link was last seen red or yellow [s]
        self._stop_terms: tuple | None = None  # the ego's decel, tau, accel and max speed (SUMO's)

    def _lane_len(self, lane: str) -> float:
        length = self._lane_length.get(lane)
        if length is None:
            length = self._lane_length[lane] = self.sim.lane.getLength(lane)
        return length

    def speed(self, v: float, dt: float, s: float = 0.0, lane_changes=()) -> float:
        """The speed for the next step from speed v, never above the speed profile (`profile`,
        when set) over the stretch the step covers; `s` is the ego's progress along its path and
        `lane_changes` the path's lane changes as (s_start, s_end, side), side +1 left, -1 right:
        the ego waits at the start of one (at most _LANE_CHANGE_STOP_INTO_M into it) until the target lane has a gap."""
        p = self.params
        vehicle = self.sim.vehicle
        ego = self.veh_id
        self._s, self._dt = s, dt
        v_next = min(p.set_speed_mps, v + p.accel_mps2 * dt)
        if self.profile is not None:  # no faster than the target speed over the stretch this step covers
            v_next = min(v_next, self.profile.cap(s, v_next * dt))
        reason, foe = "cruise", ""
        # beyond `reach` neither a leader nor a stop line lowers v_next: their checks are skipped there
        reach = self._reach_m(v_next, v, dt)
        leader = vehicle.getLeader(ego, p.lookahead_m) if self.held_at is None else self._held_leader(p.lookahead_m)
        if leader and leader[0] and leader[1] < reach:
            lid, gap = leader
            v_follow = vehicle.getFollowSpeed(ego, v, gap, vehicle.getSpeed(lid), vehicle.getDecel(lid), lid)
            if v_follow < v_next:
                v_next, reason, foe = v_follow, "leader", lid
        if self.held_at is None:  # the ego's lane and position, for the checks below
            lane = vehicle.getLaneID(ego)
            at = self.at = (lane, vehicle.getLanePosition(ego) if lane else 0.0)
        else:  # (SUMO's picture of it waits before the junction its multi-point turn is in)
            at = self.at = self.held_at
            lane = at[0]
        for lid, gap in self._overhanging_leaders(reach, leader[0] if leader else "", at):
            v_follow = vehicle.getFollowSpeed(ego, v, gap, vehicle.getSpeed(lid), vehicle.getDecel(lid), lid)
            if v_follow < v_next:
                v_next, reason, foe = v_follow, "leader", lid
        lateral = vehicle.getLateralLanePosition(ego)
        if abs(lateral) > _LANE_CHANGE_OFFSET_M:  # drifting into a neighbour lane: mind its leaders too
            # (in a lane change all of them: its body is on its way over; else those it comes near)
            changing = any(s_start - _LANE_CHANGE_COMMIT_M <= s < s_end for s_start, s_end, _side in lane_changes)
            for lid, gap in vehicle.getNeighbors(ego, 2 if lateral > 0 else 3):  # mode: +1 right, +2 leaders
                if gap >= reach or (not changing and self._clear_beside(lid, lateral, lane)) or self._crossing_ahead_of(lid):
                    continue
                v_follow = vehicle.getFollowSpeed(ego, v, gap, vehicle.getSpeed(lid), vehicle.getDecel(lid), lid)
                if v_follow < v_next:
                    v_next, reason, foe = v_follow, "leader", lid
        for lid, gap in self._straddling_leaders(lateral, reach, lane):  # beside, but reaching over into the ego's lane
            v_follow = vehicle.getFollowSpeed(ego, v, gap, vehicle.getSpeed(lid), vehicle.getDecel(lid), lid)
            if v_follow < v_next:
                v_next, reason, foe = v_follow, "leader", lid
        if self.held_at is not None:
            pass  # held in its multi-point turn's junction it is committed: the picture's light is behind it
        elif self._tls_far is None or s > self._tls_far[0] or self._tls_far[1] <= 0 or reach == math.inf:
            lights = vehicle.getNextTLS(ego)
            # none on the rest of the route SUMO holds (until route_changed), or the first beyond reach
            self._tls_far = None if lights else (math.inf, _TLS_SKIP_STEPS)
            if self._light_stop:  # a light passed or green: its decision is dropped
                held = {(tls, index) for tls, index, _dist, state in lights if state in _HOLD_STATES}
                self._light_stop = {k: stop for k, stop in self._light_stop.items() if k in held}
            for _tls, _index, dist, state in lights:
                if dist > p.lookahead_m or dist >= reach:
                    if lights[0][2] == dist:  # the first is out of reach until the ego has come this far
                        # (beyond the lookahead, or out of reach at any speed up to the set speed)
                        far = dist - min(self._reach_m(p.set_speed_mps, p.set_speed_mps, 0.0), p.lookahead_m)
                        self._tls_far = (s + (far - _TLS_SKIP_MARGIN_M) / _TLS_SKIP_RATE, _TLS_SKIP_STEPS)
                    break
                if state in _HOLD_STATES:
                    self._light_closed_at[(_tls, _index)] = self.sim.simulation.getTime()
                    can_stop = state in _STOP_STATES or dist >= v * v / (2.0 * p.decel_mps2)
                    if not self._light_stop.setdefault((_tls, _index), can_stop):
                        continue  # too close to stop when it turned yellow: on through it
                    # a multi-point turn through this light's junction stops where it yields, before
                    # the line: creeping up to the line, its front (swinging out ahead of the rear
                    # axle whose speed this sets) would cross it, and inside SUMO names no light
                    d_line = dist - max(self._turn_stop_back(dist, lane), LINE_STOP_BACK_M)
                    v_stop = vehicle.getStopSpeed(ego, v, max(d_line, 0.0))
                    if v_stop < v_next:
                        v_next, reason = v_stop, "light"
                    break
                entering = self._turn_entering(dist, lane)
                if entering is not None:  # green for a multi-point turn through this light's junction
                    v_turn = self._turn_light_speed(v, dist, *entering, _tls, _index)
                    if v_turn < v_next:
                        v_next, reason = v_turn, "light"
        else:
            self._tls_far = (self._tls_far[0], self._tls_far[1] - 1)
        for s_start, s_end, side in lane_changes:
            # (each check below only when its speed would lower v_next: its blocker is then looked for)
            if s - _LANE_CHANGE_COMMIT_M < s_start <= s + p.lookahead_m:
                to_stop = s_start + _LANE_CHANGE_STOP_INTO_M - s
                v_stop = vehicle.getStopSpeed(ego, v, max(to_stop, 0.0)) if to_stop < reach else math.inf
                if v <= _LANE_CHANGE_CREEP_MPS:
                    v_stop = max(v_stop, v - p.decel_mps2 * dt)
                if v_stop < v_next:
                    blocker = self._gap_blocker(v, s_start, s_end, side)
                    if blocker is not None:
                        v_next, reason, foe = v_stop, "gap", blocker
                break
            if s_start <= s < s_end:  # under way: hold still while a vehicle is beside on the target lane
                v_hold = max(v - p.emergency_decel_mps2 * dt, 0.0)
                if v_hold < v_next:
                    beside = self._beside(self._target_lane(side, s_end))
                    if beside is not None:
                        v_next, reason, foe = v_hold, "gap", beside
                break
        yielding = self._yield_speed(v, v_next, at)
        if yielding is not None:
            v_next, reason, foe = yielding[0], "yield", yielding[1]
        self.reason, self.foe = reason, foe
        v_next = max(v_next, v - p.emergency_decel_mps2 * dt)
        return v_next if v_next > _V_STOP else 0.0

    def _held_leader(self, lookahead: float) -> tuple[str, float] | None:
        """getLeader's answer (the vehicle, the gap to its back less the ego's minGap) from where
        the ego really is while SUMO's picture of it is held (`held_at`): the nearest vehicle
        ahead of its front on the lanes of its lane track from there on (each once), within
        `lookahead` m; not on the lane the picture is on (a reverse piece may come back onto it,
        where the vehicles that followed the ego wait behind the picture). SUMO's getLeader reads
        the picture, waiting at the line behind it."""
        track, (lane, pos) = self.lane_track, self.held_at
        vehicle, on_lane = self.sim.vehicle, self.sim.lane.getLastStepVehicleIDs
        offset, seen, best = -pos, {vehicle.getLaneID(self.veh_id)} - {lane}, None
        for name in track.lane_ids[track.index_at(self._s):]:
            if name in seen:
                continue
            seen.add(name)
            for other in on_lane(name):
                if other == self.veh_id:
                    continue
                x = vehicle.getLanePosition(other)
                if name == lane and x <= pos:
                    continue  # behind its front
                gap = offset + x - vehicle.getLength(other) - self.params.min_gap_m
                if best is None or gap < best[1]:
                    best = (other, gap)
            if best is not None:
                return best
            offset += self._lane_len(name)
            if offset > lookahead:
                break
        return None

    def _reach_m(self, v_cap: float, v: float, dt: float) -> float:
        """A distance beyond which SUMO's stop speed (getStopSpeed) of the ego at speed v, and so
        its follow speed behind any leader (getFollowSpeed: the leader's own braking distance adds
        to the gap), is at least v_cap: twice the braking distance at v_cap plus the reaction
        time's travel (the ego's decel and tau from SUMO), plus _REACH_MARGIN_M; infinite when
        v_cap is above what SUMO lets the ego reach in a step (v plus its vType's accel x dt, its
        max speed), which caps both speeds."""
        if not self.skip_out_of_reach:
            return math.inf
        terms = self._stop_terms
        if terms is None:
            vehicle, ego = self.sim.vehicle, self.veh_id
            terms = self._stop_terms = (vehicle.getDecel(ego), vehicle.getTau(ego), vehicle.getAccel(ego),
                                        vehicle.getMaxSpeed(ego))
        b, tau, accel, v_max = terms
        if v_cap > v + accel * dt or v_cap > v_max:
            return math.inf
        return 2.0 * (0.5 * v_cap * v_cap / b + v_cap * tau) + _REACH_MARGIN_M

    def _overhanging_leaders(self, reach: float, named: str = "", at: tuple[str, float] | None = None
                             ) -> list[tuple[str, float]]:
        """Vehicles ahead whose front has left the ego's lane for one of its successors while
        their back is still on it, with their gap (getLeader's: to the back, less the ego's
        minGap), those `reach` or more ahead and `named` (getLeader's own) left out. SUMO counts
        such a vehicle on the ego's lane (a gap below the minGap is a collision there), but
        getLeader, looking along the ego's route, has named the next vehicle on the route
        instead when the overhanging one turns off it (a Fig. 1 run: an ego standing behind an
        ego at a light followed it into its right turn, 2.45 m behind its back). `at`: the ego's
        lane and lane position (asked when not given)."""
        vehicle = self.sim.vehicle
        lane, pos = at if at is not None else (vehicle.getLaneID(self.veh_id), None)
        if not lane:
            return []
        length = self._lane_len(lane)
        if pos is None:
            pos = vehicle.getLanePosition(self.veh_id)
        if length - pos > reach + _OVERHANG_MAX_M:
            return []
        out = []
        min_gap = None
        for successor in self._successors(lane):
            for other in self.sim.lane.getLastStepVehicleIDs(successor):
                back = vehicle.getLanePosition(other) - vehicle.getLength(other)  # < 0: on the ego's lane
                if back >= 0.0 or other == named or other == self.veh_id:
                    continue
                if min_gap is None:
                    min_gap = vehicle.getMinGap(self.veh_id)
                gap = length + back - pos - min_gap
                if gap < reach:
                    out.append((other, gap))
        return out

    def _successors(self, lane: str) -> tuple[str, ...]:
        """The lanes SUMO's links lead to from `lane` (a junction's internal lane where there is one)."""
        out = self._next_lanes.get(lane)
        if out is None:
            out = self._next_lanes[lane] = tuple(dict.fromkeys(link[4] or link[0] for link in self.sim.lane.getLinks(lane)))
        return out

    def _crossing_ahead_of(self, other: str) -> bool:
        """Whether vehicle `other` is on an internal lane the ego's lane track does not take: a car
        crossing the junction ahead, which SUMO's neighbour query names as a leader of the lane
        beside (its link leader there). It is the junction checks' (`_yield_speed`): taken for a
        leader, on Fig. 1 the ego braked from 3 m/s to a stop within 0.35 s in the middle of its
        lane change, and the car following it on the target lane drove up within its minGap."""
        lane = self.sim.vehicle.getLaneID(other)
        return lane[:1] == ":" and (self.lane_track is None or lane not in self.lane_track.lanes)

    def _straddling_leaders(self, lateral: float, reach: float = math.inf, ego_lane: str | None = None
                            ) -> list[tuple[str, float]]:
        """Leaders on the lanes beside the ego's (getNeighbors) whose body reaches into the ego's
        width (plus _STRADDLE_MARGIN_M): a vehicle of SUMO's sublane model part way through a lane
        change, which getLeader, looking along the ego's own lane only, does not name; and those
        on the lanes beside the next road of its lane track (`_straddling_ahead`). `lateral` is
        the ego's offset from its lane's centre, `ego_lane` its lane (asked when not given);
        leaders `reach` or more ahead are left out."""
        vehicle, ego = self.sim.vehicle, self.veh_id
        if ego_lane is None:
            ego_lane = vehicle.getLaneID(ego)
        out = self._straddling_ahead(reach, ego_lane)
        if self._lanes_of_edge(ego_lane) < 2:
            return out  # no lane beside on the ego's road
        for mode in (2, 3):  # leaders on the left, on the right (the side is read from the lanes)
            for lid, gap in vehicle.getNeighbors(ego, mode):
                if gap < reach and self._clear_beside(lid, lateral, ego_lane) is False:
                    out.append((lid, gap))
        return out

    def _straddling_ahead(self, reach: float, ego_lane: str) -> list[tuple[str, float]]:
        """The vehicles on the lanes beside the lane the ego's track takes on the next road after
        `ego_lane` (the ego's lane of `at`; the lanes of a junction between), where that road
        begins less than `reach` (and the lookahead) ahead of its front, whose body reaches into
        that lane (the ego at its centre), with the gap to their back less the ego's minGap.
        getNeighbors looks beside the ego's own road only: on Fig. 1 the ego, coming out of a
        left turn, drove up within SUMO's minGap of a car changing lanes at the start of the road
        it turned onto, its back still over the ego's lane."""
        track = self.lane_track
        if track is None or not ego_lane or reach <= 0.0:
            return []
        lanes, vehicle = self.sim.lane, self.sim.vehicle
        i = self._track_i = track.index_at(self._s, self._track_i)
        ids = track.lane_ids
        if ids[i] != ego_lane or self.at[0] != ego_lane:
            return []  # off its track (SUMO has it on another lane)
        ahead = self._lane_len(ego_lane) - self.at[1]
        edge = track.edge_ids[i]
        j = i + 1
        while j < len(ids) and (ids[j].startswith(":") or track.edge_ids[j] == edge):
            if track.edge_ids[j] == edge:
                return []  # a lane change on this road comes first
            ahead += self._lane_len(ids[j])
            j += 1
        limit = min(reach, self.params.lookahead_m)
        if j >= len(ids) or ahead >= limit or self._lanes_of_edge(ids[j]) < 2:
            return []
        out, target, min_gap = [], ids[j], None
        next_edge, index = track.edge_ids[j], track.lane_indices[j]
        for k in range(self._lanes_of_edge(target)):
            beside = f"{next_edge}_{k}"
            if k == index or not lanes.getLastStepVehicleNumber(beside):
                continue
            for other in lanes.getLastStepVehicleIDs(beside):
                back = vehicle.getLanePosition(other) - vehicle.getLength(other)
                if other == self.veh_id or ahead + back >= limit or self._clear_beside(other, 0.0, target) is not False:
                    continue
                if min_gap is None:
                    min_gap = vehicle.getMinGap(self.veh_id)
                out.append((other, ahead + max(back, 0.0) - min_gap))
        return out

    def _clear_beside(self, other: str, lateral: float, ego_lane: str) -> bool | None:
        """Whether vehicle `other`, on another lane of the ego's road, keeps its body clear of the
        ego's width, at `lateral` from the centre of its lane `ego_lane`, by _STRADDLE_MARGIN_M;
        None when it is on another road or on the ego's lane. Its body across the ego's lane is
        read from its own lateral offset and its heading against its lane's: SUMO's sublane model
        turns a car changing lanes, and one that stopped part way at a lane's end stood 29
        degrees across it, its back 2 m over the ego's lane, on Fig. 1 (the ego drove past it
        into its back). A leader on the lane beside is not the ego's leader while it is clear:
        on game/A10KW the ego, 0.76 m off its lane's centre coming off a turn onto a 7.8 m
        roundabout road, took a car standing on the lane beside (0.64 m between their bodies)
        for its leader and stopped 2.43 m behind it, within SUMO's minGap, and the car, waiting
        to change into the ego's lane, took the ego for a blocking follower: both waited until
        the run ended stuck. (In a lane change every leader on the target lane counts: the ego's
        body is on its way over.)"""
        edge, index = ego_lane.rsplit("_", 1) if "_" in ego_lane else (ego_lane, "0")
        vehicle = self.sim.vehicle
        other_lane = vehicle.getLaneID(other)
        other_edge, other_index = other_lane.rsplit("_", 1) if "_" in other_lane else (other_lane, "0")
        if other_edge != edge or other_index == index:
            return None
        side = 1 if int(other_index) > int(index) else -1  # lane indices grow to the left
        # its front's centre across the ego's lane, from the lane's centre (to the left), and its back's
        front = side * 0.5 * (self._lane_width(ego_lane) + self._lane_width(other_lane)) \
            + vehicle.getLateralLanePosition(other)
        turned = math.radians((vehicle.getAngle(other) - self.sim.lane.getAngle(other_lane, vehicle.getLanePosition(other))
                               + 180.0) % 360.0 - 180.0)  # clockwise: its back is to the left
        back = front + vehicle.getLength(other) * math.sin(turned)
        half = 0.5 * self._width(other) * abs(math.cos(turned))
        reach_in = 0.5 * self._width(self.veh_id) + _STRADDLE_MARGIN_M
        return min(front, back) - half >= lateral + reach_in or max(front, back) + half <= lateral - reach_in

    def _lanes_of_edge(self, lane: str) -> int:
        """The number of lanes of `lane`'s edge (0 off the road)."""
        n = self._edge_lanes.get(lane)
        if n is None:
            n = self._edge_lanes[lane] = self.sim.edge.getLaneNumber(self.sim.lane.getEdgeID(lane)) if lane else 0
        return n

    def route_changed(self) -> None:
        """SUMO's route of the ego has changed (setRoute): the lights ahead are asked anew."""
        self._tls_far = None

    def _width(self, veh_id: str) -> float:
        width = self._widths.get(veh_id)
        if width is None:
            width = self._widths[veh_id] = self.sim.vehicle.getWidth(veh_id)
        return width

    def _lane_width(self, lane: str) -> float:
        width = self._lane_widths.get(lane)
        if width is None:
            width = self._lane_widths[lane] = self.sim.lane.getWidth(lane) if lane else 0.0
        return width

    def _target_lane(self, side: int, s: float | None = None) -> str:
        """The lane a change to `side` goes to: from the lane track at progress s where there is
        one, else the neighbour of the ego's lane on its edge ("" if there is none)."""
        track = self.lane_track
        if track is not None and s is not None:
            lane = track.lane_ids[track.index_at(s)]
            if not lane.startswith(":"):
                return lane
        lane = self.sim.vehicle.getLaneID(self.veh_id)
        if not lane or lane.startswith(":"):
            return ""
        edge, index = lane.rsplit("_", 1)
        target = int(index) + (1 if side > 0 else -1)
        return f"{edge}_{target}" if 0 <= target < self.sim.edge.getLaneNumber(edge) else ""

    def _gap_blocker(self, v: float, s_start: float, s_end: float, side: int) -> str | None:
        """The vehicle that keeps a lane change over [s_start, s_end] to `side` from starting
        now, or None. On the target lane (every vehicle there, not only the nearest: SUMO's
        neighbour query misses some) the gaps are SUMO's own secure gaps, as its lane-change
        model checks them: a follower must have room to brake to the ego's speed behind it
        (vehicle.getSecureGap of the follower), a leader must be a secure gap ahead of the ego
        (the ego then follows it through the change, its lateral motion tied to its progress)
        and, should it brake to a stop, leave the ego room to reach the change's middle, where
        SUMO puts the ego onto the target lane (its follower there sees the ego from then on);
        no vehicle may be beside. Where the change ends on a road the ego has not reached yet (a
        short road after a junction), no vehicle may stand within the stretch the change needs."""
        p, vehicle, ego = self.params, self.sim.vehicle, self.veh_id
        target = self._target_lane(side, s_end)
        if not target:
            return None
        ego_lane = vehicle.getLaneID(ego)
        if ego_lane.rsplit("_", 1)[0] == target.rsplit("_", 1)[0]:  # the change is on this road
            ego_front = vehicle.getLanePosition(ego) + max(s_start - self._s, 0.0)
            for other in self.sim.lane.getLastStepVehicleIDs(target):
                if other == ego:
                    continue
                front = vehicle.getLanePosition(other)
                back = front - vehicle.getLength(other)
                v_other = vehicle.getSpeed(other)
                if front <= ego_front - self.length_m:  # behind
                    # SUMO's secure gap is net of the follower's minGap, and SUMO counts a gap below the
                    # minGap as a collision: the minGap instead of the margin where it is larger
                    # against an ego that may have to stop before the change is done (it yields
                    # and follows on the way): SUMO's follower sees the ego only once SUMO puts it
                    # onto the target lane, and came up within its minGap of a slowed ego's back
                    secure = vehicle.getSecureGap(other, v_other, 0.0, p.decel_mps2, ego)
                    if ego_front - self.length_m - front < secure + max(vehicle.getMinGap(other), _LANE_CHANGE_MARGIN_M):
                        return other
                elif back >= ego_front:  # ahead
                    decel_other = vehicle.getDecel(other)
                    secure = vehicle.getSecureGap(ego, v, v_other, decel_other, other)
                    if back - ego_front < secure + max(p.min_gap_m, _LANE_CHANGE_MARGIN_M):
                        return other
                    # room to reach the middle of the change, where SUMO puts the ego onto the
                    # target lane, with the leader braking to a stop: the target lane's follower
                    # sees the ego only there, and came up within its minGap of an ego that had
                    # stopped part way for this leader (a fleet run on Fig. 1)
                    stop_at = back + 0.5 * v_other * v_other / decel_other
                    if stop_at - ego_front < 0.5 * (s_end - s_start) + p.min_gap_m:
                        return other
                else:
                    return other  # beside
            return None
        track = self.lane_track
        if track is None:
            return None
        pos_end = track.lane_pos(s_end) + self.length_m + _LANE_CHANGE_GAP_M
        for other in self.sim.lane.getLastStepVehicleIDs(target):
            if other == ego:
                continue
            back = vehicle.getLanePosition(other) - vehicle.getLength(other)
            if back < pos_end and vehicle.getLanePosition(other) > -_LANE_CHANGE_GAP_M:
                return other
        return None

    def _beside(self, target: str) -> str | None:
        """A vehicle on `target`, the lane a change under way goes to, that overlaps the ego's
        length (with a margin): moving on would swing the ego into it."""
        vehicle, ego = self.sim.vehicle, self.veh_id
        lane = vehicle.getLaneID(ego)
        if not target or not lane or lane.rsplit("_", 1)[0] != target.rsplit("_", 1)[0]:
            return None
        front = vehicle.getLanePosition(ego)
        for other in self.sim.lane.getLastStepVehicleIDs(target):
            if other == ego:
                continue
            o_front = vehicle.getLanePosition(other)
            if o_front > front - self.length_m - 1.0 and o_front - vehicle.getLength(other) < front + 2.0:
                return other
        return None

    def _foe_lanes(self, lane: str, to_lane: str) -> tuple[str, ...]:
        """Foe lanes of the link to `to_lane`. getNextLinks names the link of the lane the route
        continues from, which is a neighbour of the ego's lane before a lane change."""
        lanes = self.sim.lane
        if not any(link[0] == to_lane for link in lanes.getLinks(lane)):
            edge = lanes.getEdgeID(lane)
            lane = next((f"{edge}_{i}" for i in range(self.sim.edge.getLaneNumber(edge))
                         if any(link[0] == to_lane for link in lanes.getLinks(f"{edge}_{i}"))), None)
            if lane is None:
                return ()
        return tuple(lanes.getFoes(lane, to_lane))

    def _junction_foes(self, lane: str, to_lane: str, via: str, split: bool = True
                       ) -> tuple[tuple[str, ...], tuple[str, ...], tuple[float, ...]]:
        """The foe lanes (lane.getFoes) and crossing internal lanes (lane.getInternalFoes of `via`)
        the ego yields to on its link from `lane` to `to_lane`, and for each foe lane how far along
        `via` its vehicles' path is cleared (`_clear_along`). A left turn with an internal
        waiting point (its internal lane `via` leads to a second one) yields at the stop line only
        to those of the part before that point; the rest (the oncoming traffic) it yields to at the
        point, inside the junction, as SUMO's drivers do: from there it crosses only the oncoming
        lanes, and when their light turns it clears the junction. Without `split` the foes of both
        parts are yielded to at the line."""
        sim = self.sim
        foe_lanes = self._foe_lanes(lane, to_lane) if lane[0] != ":" else tuple(sim.lane.getFoes(lane, to_lane))
        crossing = tuple(sim.lane.getInternalFoes(via)) if via else ()
        after = next((link for link in sim.lane.getLinks(via) if link[0] == to_lane), None) if via else None
        if not split and after is not None and after[4]:
            crossing += tuple(sim.lane.getInternalFoes(after[4]))
        elif after is not None and after[4]:  # via ends at a waiting point; after[4] is the part after it
            # the foes there, and the internal lanes their vehicles cross the junction on
            later_foes = set(sim.lane.getFoes(via, to_lane))
            later_crossing = {f for f in later_foes if f[0] == ":"} | {
                link[4] for f in later_foes if f[0] != ":" for link in sim.lane.getLinks(f) if link[4]}
            foe_lanes = tuple(f for f in foe_lanes if f not in later_foes)
            crossing = tuple(c for c in crossing if c not in later_crossing)
        foe_lanes = tuple(dict.fromkeys(foe_lanes))  # (getFoes names a lane once per link)
        return foe_lanes, crossing, tuple(self._clear_along(via, f, crossing) for f in foe_lanes)

    def _clear_along(self, via: str, foe_lane: str, crossing: tuple[str, ...], then: str = "") -> float:
        """How far along internal lane `via` (and `then`, the ego's part after its waiting point,
        when given) [m] the ego's front must come before its back has cleared the paths of the
        vehicles from `foe_lane` (minus the ego's length): the last crossing of its centre line
        with those of the foe's connections (their internal lanes among `crossing`, with the part
        after a left turn's waiting point; a foe lane that is internal itself: its own), plus a
        foe's half width across it and _CROSS_MARGIN_M. The whole length where a connection's
        centre line does not cross it (a merge into the same lane, say)."""
        sim = self.sim
        if not via:
            return 0.0
        ego, length, total = self._ego_line(via, then)
        if foe_lane[0] == ":":
            firsts = [foe_lane]
        else:
            vias = [link[4] for link in sim.lane.getLinks(foe_lane) if link[4]]
            firsts = [v for v in vias if v in crossing] or vias
        if not firsts or total <= 0.0:
            return length
        last = 0.0
        for first in firsts:
            parts = [first]
            nxt = sim.lane.getLinks(first)
            if nxt and nxt[0][4]:  # a left turn's part after its waiting point
                parts.append(nxt[0][4])
            crossed = _last_crossing_m(ego, [np.asarray(sim.lane.getShape(part), float)[:, :2] for part in parts],
                                       0.5 * _FOE_WIDTH_M, _CROSS_MARGIN_M)
            if crossed < 0.0:
                return length  # no crossing: the conflict may lie anywhere (a merge)
            last = max(last, crossed)
        return min(length, last * length / total)

    def _foe_links(self, foe: str, foe_lane: str, crossing_lanes: tuple[str, ...]) -> tuple[int, ...] | None:
        """The links from `foe_lane` (indices into lane.getLinks) by which vehicle `foe`'s route
        (from its road, foe_lane's or one before it) leaves it that meet the ego's link (their
        internal lane, or its part after a waiting point, among `crossing_lanes`), as SUMO's
        drivers look at the foe links only: () when its route takes none of them (or ends on
        that road, or does not come onto it), None when that is not known (an internal foe lane;
        a foe that must change lanes first: then all of them)."""
        if foe_lane[0] == ":" or not crossing_lanes:
            return None
        on = self._road_after(foe, self._edge_of(foe_lane))
        if on is None:
            return None
        next_road, before = on
        if not next_road:
            return ()  # its route does not come this way, or ends on that road
        key = ("foe links", foe_lane, next_road, crossing_lanes, before)
        links = self._prio_lanes.get(key, False)
        if links is False:
            lanes = self.sim.lane
            crossing = set(crossing_lanes)
            ahead = [(i, link) for i, link in enumerate(lanes.getLinks(foe_lane))
                     if self._edge_of(link[0]) == next_road]
            if not ahead:  # it changes lanes before the junction: onto another one, coming from before
                links = () if before else None
            else:
                links = tuple(i for i, link in ahead if not link[4] or link[4] in crossing or any(
                    after[4] in crossing for after in lanes.getLinks(link[4]) if after[4]))
            self._prio_lanes[key] = links
        return links

    def _road_after(self, foe: str, edge: str) -> tuple[str, bool] | None:
        """(the road vehicle `foe`'s route takes after `edge`, from where it is on; "" when its
        route does not come onto `edge` or ends there, whether it is still on a road before it),
        or None when its route position is not known."""
        vehicle = self.sim.vehicle
        route, k = vehicle.getRoute(foe), vehicle.getRouteIndex(foe)
        if k < 0 or k >= len(route):
            return None
        before = route[k] != edge  # a vehicle on a lane before the road
        if before:
            try:
                k = route.index(edge, k + 1)
            except ValueError:
                return "", before
        return (route[k + 1] if k + 1 < len(route) else ""), before

    def _changes_off(self, foe: str, lane: str) -> bool:
        """Whether vehicle `foe`'s route comes onto `lane`'s road and goes on by none of that
        lane's links (it changes lanes to go on)."""
        on = self._road_after(foe, self._edge_of(lane))
        if on is None or not on[0]:
            return False
        key = ("goes on", lane, on[0])
        goes_on = self._prio_lanes.get(key)
        if goes_on is None:
            goes_on = self._prio_lanes[key] = any(self._edge_of(link[0]) == on[0] for link in self.sim.lane.getLinks(lane))
        return not goes_on

    def _edge_of(self, lane: str) -> str:
        return lane.rsplit("_", 1)[0]

    def _held(self, foe_lane: str, crossing_lanes: tuple[str, ...]) -> bool:
        """Whether every link from `foe_lane` that crosses the ego's link shows red: a vehicle
        there waits at its own light and is not due."""
        links = [link for link in self.sim.lane.getLinks(foe_lane) if not crossing_lanes or link[4] in crossing_lanes]
        if not links:
            links = self.sim.lane.getLinks(foe_lane)
        return bool(links) and all(link[5] in _STOP_STATES for link in links)

    def _yield_speed(self, v: float, v_next: float = math.inf, at: tuple[str, float] | None = None
                     ) -> tuple[float, str] | None:
        """(stop speed, foe) while the junction ahead is not clear for the ego, when that speed is
        below `v_next` (the speed chosen so far: the junction is only looked at then), else None.
        The ego stops LINE_STOP_BACK_M before the stop line while a vehicle is on a crossing lane of the junction
        (lane.getInternalFoes of the link) or one on a foe lane (lane.getFoes) is due before the
        ego has crossed: any such vehicle on a link without priority (yield), one that can no
        longer stop on a link with priority (a foe clearing on yellow); in a turn also a vehicle
        coming up on the lane beside on the outside, which the body's front swings over (SUMO does
        not see that conflict: the two links are not foes). A left turn with an internal waiting
        point yields at the line only for the part before the point, and for the rest at the
        point, WAITING_POINT_BACK_M before it, inside the junction (see _junction_foes); past
        where it can stop for the point it is committed. A multi-point turn through the junction
        yields before the line for the whole turn (`_turn_speed`). `at`: the ego's lane and lane
        position (asked when not given)."""
        sim, p = self.sim, self.params
        lane = at[0] if at is not None else sim.vehicle.getLaneID(self.veh_id)
        if not lane:
            return None
        dist = self._lane_len(lane) - (at[1] if at is not None else sim.vehicle.getLanePosition(self.veh_id))
        turn = self._turn_ahead(dist + turn_stop_back_m(self._lane_width(lane)) + _TURN_AHEAD_SLACK_M) if self.reverse_s else None
        if turn is not None:
            if lane[0] != ":":
                return self._turn_speed(v, v_next, dist, lane, turn)
            if internal_lane_junction(lane) == turn[2]:
                return None  # inside the turn's junction: committed
        if lane[0] == ":":  # in a junction: an internal lane has one link on (SUMO names none for a moveToXY vehicle)
            inside = self._inside_speed(v, v_next, lane)
            if inside is not None:
                return inside
            after = self._waiting_point(lane)
            if after is None:
                return None
            back = self._point_back(lane, after)
            return self._point_speed(v, v_next, dist - back, lane, after, back)
        if dist > v * v / (2.0 * p.decel_mps2) + p.set_speed_mps * p.yield_margin_s + 10.0:
            return None
        v_stop = sim.vehicle.getStopSpeed(self.veh_id, v, max(dist - LINE_STOP_BACK_M, 0.0))
        if v_stop < v - p.decel_mps2 * self._dt:
            # too near for that (a foe due just after the ego set off from there): stop by the line
            # itself, braking no harder than that takes (it had braked at its emergency decel)
            v_line = sim.vehicle.getStopSpeed(self.veh_id, v, max(dist - _LINE_STOP_MIN_M, 0.0))
            v_stop = max(v_stop, min(v - p.decel_mps2 * self._dt, v_line))
        if v_stop >= v_next:  # (and so is its stop speed for a waiting point beyond the line)
            return None
        links = sim.vehicle.getNextLinks(self.veh_id)
        if not links:
            return None
        to_lane, has_prio, _open, _has_foe, via, _state, direction, length = links[0]
        due = self._due(v, dist, v_stop, lane, to_lane, via, has_prio, direction, length)
        if due is not None or not via:
            return due
        after = self._waiting_point(via, to_lane)
        if after is None:
            return None
        back = self._point_back(via, after)
        return self._point_speed(v, v_next, max(dist + self._lane_len(via) - back, dist), via, after, back)

    def _inside_speed(self, v: float, v_next: float, lane: str) -> tuple[float, str] | None:
        """(stop speed, foe) in the junction of internal lane `lane`, where the ego's path crosses
        links whose drivers do not yield to it (`_path_conflicts`: an unregulated junction, or
        internal lanes SUMO makes no foes of the ego's), while a vehicle coming on one of them is
        due in a way the ego has not yet entered and can still stop _INSIDE_STOP_M short of
        (by its braking distance): due as at the line (`_foe_coming` by the links' own terms; on the link's
        internal lane, `_inside_due`), by when the ego's back clears that way from where it is
        now. The ego then stops _INSIDE_STOP_M short of the nearest such way, unless a vehicle
        would come into a way it stands in, and has not cleared, while it waits (as long as the
        foe takes to reach the ego, _INSIDE_WAIT_MIN_S at least) and then clears it: there it
        drives on. At the line nothing had been due; randomTrips on a network without fringe
        inserts cars at their top speed inside the map, and on spider6x3 one was, 50 m before
        the centre, 1.3 s after the ego had set off, and drove into it."""
        crossing = self._crossing_ahead(internal_lane_junction(lane))
        extra = self._prio_lanes.get(("path", crossing)) if crossing is not None else None
        if not extra:
            return None
        p, sim = self.params, self.sim
        entry, a_now = extra[3], self._s - extra[3]  # the ego's front, how far into the junction
        length = crossing[1] - entry
        # (a way it can still stop short of: it brakes once the stop speed there falls below v,
        # a step or two after the way came within its braking distance)
        d_free = v * v / (2.0 * p.decel_mps2) + _INSIDE_STOP_M - 2.0 * v * self._dt

        def horizon_of(a: float, v0: float = v, wait: float = 0.0) -> float:
            return wait + self._cross_horizon(v0, -a_now, length, entry, a)

        ahead, stood_in = [], []  # (foe lane, {link index: terms}) of the ways ahead, and of those it is in
        for foe_lane, _conflict, along, terms in extra[1]:
            if along is None or not terms:
                continue  # (a link merging onto the ego's lanes: its vehicles come up behind it)
            way = {k: t for k, t in terms.items() if t[0] is not None and t[2] is not None and t[0] > a_now}
            front = {k: t for k, t in way.items() if t[2] - a_now > d_free}
            if front:
                ahead.append((foe_lane, front))
            if len(front) < len(way):
                stood_in.append((foe_lane, {k: t for k, t in way.items() if k not in front}))
        hits = []
        for foe_lane, front in ahead:
            foe = self._inside_due(foe_lane, front, v, a_now, horizon_of)
            if foe is not None:
                hits.append((min(t[2] for t in front.values()) - a_now - _INSIDE_STOP_M, foe))
        if not hits:
            return None
        d_stop, foe = min(hits)
        v_stop = sim.vehicle.getStopSpeed(self.veh_id, v, max(d_stop, 0.0))
        if v_stop >= v_next:
            return None
        x, y = sim.vehicle.getPosition(foe)
        ego_x, ego_y = sim.vehicle.getPosition(self.veh_id)
        wait = max(math.hypot(x - ego_x, y - ego_y) / max(sim.vehicle.getSpeed(foe), 1.0), _INSIDE_WAIT_MIN_S)
        for foe_lane, way in stood_in:
            if self._inside_due(foe_lane, way, 0.0, a_now, lambda a: horizon_of(a, 0.0, wait)) is not None:
                return None  # it would stand in a way a vehicle comes into: driving on is the lesser risk
        return v_stop, foe

    def _inside_due(self, foe_lane: str, terms: dict, v: float, a_now: float, horizon_of) -> str | None:
        """`_inside_speed`'s due test of the links from `foe_lane` with `terms` (`_link_terms`,
        keyed by link index), the ego at speed v with its front `a_now` m into the junction:
        a vehicle on foe_lane or before it (`_foe_coming`), or one on such a link's internal
        lane whose back has not cleared the ego's way, moving, that reaches it within
        horizon_of(along) (at _UNAWARE_SPEED_SHARE of the link's limit at least; no farther
        than it can drive at its top speed), unless it will have passed before the ego comes
        into it (`_passes_before`)."""
        sim, vehicle = self.sim, self.sim.vehicle
        vias = self._prio_lanes.get(("vias", foe_lane))  # its links' internal lanes, asked once
        if vias is None:
            vias = self._prio_lanes[("vias", foe_lane)] = tuple(link[4] for link in sim.lane.getLinks(foe_lane))
        inner = {vias[k]: t for k, t in terms.items() if k < len(vias) and vias[k]}
        if not inner:
            return None
        table = self._link_table(terms, v, -a_now, horizon_of)
        horizon = max(horizon_of(t[0]) for t in terms.values())
        foe = self._foe_coming(foe_lane, tuple(sorted(inner)), horizon, False, unaware=True, follows=False,
                               per_link=table)
        if foe is not None:
            return foe
        for name, (a, d_in, reaches, cleared, v_lim, _clear, _merges) in inner.items():
            for other, x in self._on_or_leaving(name):
                if other == self.veh_id:
                    continue
                if x - vehicle.getLength(other) >= cleared:
                    continue  # its back has cleared the ego's way
                o_v = vehicle.getSpeed(other)
                if o_v < _FOE_STANDING_MPS or \
                        self._passes_before(other, o_v, cleared - x, self._time_in(v, reaches - a_now), v_lim):
                    continue  # (one standing there is not coming: the ego, in the junction, would wait for it for good)
                h = horizon_of(a)
                o_fast = max(o_v, _UNAWARE_SPEED_SHARE * v_lim)
                if d_in - x <= min(1.2 * o_fast * h, self._foe_reach(other, o_fast, h, v_lim)) + _FOE_MARGIN_M:
                    return other
        return None

    def _turn_speed(self, v: float, v_next: float, dist: float, lane: str, turn: tuple):
        """_yield_speed's answer before a multi-point turn through the junction at the end of
        `lane`, `dist` m ahead: it stops `turn_stop_back_m` before the line (its path cuts into the
        junction; with its front within half a lane width of the line SUMO has it on the internal
        lane, committed, where the vehicle behind it does not see its back) while a foe of the whole link (those after a
        waiting point too) is due before the ego has left the junction (`turn`'s exit), and the
        foes are looked at from _TURN_LOOK_M before its braking distance on, so that one coming
        due there still leaves room to stop. Committed once it could not stop before the line."""
        p = self.params
        if dist < v * v / (2.0 * p.emergency_decel_mps2):
            return None
        d_stop = dist - turn_stop_back_m(self._lane_width(lane))
        if d_stop > v * v / (2.0 * p.decel_mps2) + _TURN_LOOK_M:
            return None
        if d_stop >= v * v / (2.0 * p.decel_mps2):
            v_stop = self.sim.vehicle.getStopSpeed(self.veh_id, v, d_stop)
        else:  # late: brake as hard as it takes (the emergency deceleration bounds it)
            v_stop = max(v - v * v / (2.0 * max(d_stop, 0.01)) * self._dt, 0.0)
        if v_stop >= v_next:
            return None
        links = self.sim.vehicle.getNextLinks(self.veh_id)
        if not links:
            return None
        to_lane, has_prio, _open, _has_foe, via, _state, direction, length = links[0]
        return self._due(v, d_stop, v_stop, lane, to_lane, via, has_prio, direction, length, turn=turn)

    def _point_speed(self, v: float, v_next: float, d_point: float, first: str, after: tuple, back: float):
        """_yield_speed's answer for the waiting point at the end of internal lane `first`, where
        the ego stops `back` m before it (`_point_back`), `d_point` m ahead, and `after`, the link
        on from there (to the part after the point)."""
        if d_point + back < v * v / (2.0 * self.params.emergency_decel_mps2):
            return None  # past where it can stop for SUMO's point: committed
        v_point = self.sim.vehicle.getStopSpeed(self.veh_id, v, max(d_point, 0.0))
        if v_point >= v_next:
            return None
        to_lane, _prio, _open, _foe, via, _state, direction, length = after
        return self._due(v, d_point, v_point, first, to_lane, via, False, direction, length)

    def _point_back(self, first: str, after: tuple) -> float:
        """How far before the waiting point at the end of internal lane `first` the ego's front
        stops: WAITING_POINT_BACK_M, or, where its body (`body_along` its path) comes nearer than
        _POINT_CLEAR_M to the path of a foe it waits for there (their lanes' centre lines, the
        foes of `after`, the link on) before that, to where it is still clear (at most back to
        where its front enters `first`). SUMO puts the point half a vehicle's width before the
        crossing of the centre lines; the crossing's angle and the ego's own path can still put
        its nose in the foe's way: game/bs3d's 269964106 has the point on an oncoming lane's
        centre line, and the cars on it drove into the waiting ego."""
        track = self.lane_track
        key = ("point back", first, after[0])
        back = self._prio_lanes.get(key)
        if back is not None:
            return back
        back = WAITING_POINT_BACK_M
        i = track.index_at(self._s) if track is not None and self.body_along is not None else None
        while i is not None and i < len(track.lane_ids) and track.lane_ids[i] != first:
            i += 1
        if i is not None and i + 1 < len(track.lane_ids):
            s_in, s_point = float(track.s_start[i]), float(track.s_start[i + 1])
            lanes = self.sim.lane
            foe_paths = set()
            for foe in lanes.getFoes(first, after[0]):
                for inner in ([foe] if foe[0] == ":" else [link[4] for link in lanes.getLinks(foe) if link[4]]):
                    foe_paths.add(inner)
                    foe_paths.update(link[4] for link in lanes.getLinks(inner) if link[4])
            points = [densified(np.asarray(lanes.getShape(inner), float)[:, :2], _POINT_STEP_M) for inner in foe_paths]
            if points:
                grid = np.arange(s_in, s_point, _POINT_STEP_M)
                centres, headings = self.body_along(grid)
                gap = distance_to_bodies(np.concatenate(points), centres, headings, self.length_m, self._width(self.veh_id))
                near = np.flatnonzero(gap < _POINT_CLEAR_M)
                if len(near):
                    back = max(back, s_point - max(float(grid[near[0]]) - _POINT_STEP_M, s_in))
        self._prio_lanes[key] = back
        return back

    def _waiting_point(self, via: str, to_lane: str | None = None):
        """The link on from internal lane `via` (to `to_lane`; its only one without) when it leads
        to a second internal lane (a left turn's internal waiting point at via's end), else None."""
        key = ("point", via, to_lane)
        if key not in self._prio_lanes:
            after = next((link for link in self.sim.lane.getLinks(via) if to_lane is None or link[0] == to_lane), None)
            self._prio_lanes[key] = after if after is not None and after[4] else None
        return self._prio_lanes[key]

    def _due(self, v: float, dist: float, v_stop: float, lane: str, to_lane: str, via: str, has_prio: bool,
             direction: str, length: float, turn: tuple | None = None) -> tuple[float, str] | None:
        """(v_stop, foe) when a foe of the link from `lane` to `to_lane` (through internal lane
        `via`, `length` m) is due before the ego, `dist` m before its start, has crossed; else None.
        `turn`: the multi-point turn the link is crossed by (`turn_crossings`): the foes of the
        whole link, those after a waiting point too, are due until the ego has left the junction."""
        sim, p = self.sim, self.params
        key = (lane, to_lane, turn is not None)
        foes = self._prio_lanes.get(key)
        if foes is None:
            foes = self._prio_lanes[key] = self._junction_foes(lane, to_lane, via, split=turn is None)
        foe_lanes, crossing_lanes, clear_along = foes
        for crossing in crossing_lanes:
            for other, front in self._on_or_leaving(crossing):
                if other == self.veh_id:
                    continue
                if turn is None and via and self._past_ego_way(other, crossing, via, front):
                    continue  # its back has cleared the ego's way (SUMO's drivers let it go too)
                if v >= _FOE_STANDING_MPS or not self._waits_for_ego(other, crossing, via, to_lane, front):
                    return v_stop, other
        t_clear = self._clear_s(v, dist + length)
        # a multi-point turn through the junction crosses its foes' paths forward and back: each
        # foe is due until the ego has left the junction, by the path's own time (its cusps'
        # stops and reverse pieces), not SUMO's link
        t_turn = 0.0
        if turn is not None:  # (its followers wait behind SUMO's picture of it where that is held)
            t_turn = self._path_time(v, self.turn_end_s(turn)) + (0.0 if turn in self.held_turns else
                                                                  self._followers_wait_s(v, dist, lane, turn))
        t_clear = max(t_clear, t_turn)
        horizon = t_clear + p.yield_margin_s

        def horizon_of(a: float) -> float:  # by when the ego's back has cleared a path `a` m along via
            return max(self._clear_s(v, dist + min(a, length)), t_turn) + p.yield_margin_s

        by_link = turn is None and bool(via)
        crossing_ahead = self._crossing_ahead(internal_lane_junction(via)) if by_link else None
        for foe_lane, along in zip(foe_lanes, clear_along):
            # by when the ego's back has cleared this foe's path (not the whole junction; each
            # link's own where the foe's route is known, `_link_terms`)
            foe_horizon = horizon_of(along)
            per_link = None
            if by_link and foe_lane[0] != ":":
                key = ("foe terms", via, foe_lane, crossing_lanes, crossing_ahead)
                terms = self._prio_lanes.get(key)
                if terms is None:
                    terms = self._prio_lanes[key] = self._link_terms(via, "", foe_lane, set(crossing_lanes), [via])
                if terms:
                    foe_horizon = max(foe_horizon, horizon_of(max(t[0] for t in terms.values())))
                per_link = self._link_table(terms, v, dist, horizon_of)
            foe = self._foe_coming(foe_lane, crossing_lanes, foe_horizon, has_prio, per_link=per_link,
                                   far=turn is not None)
            if foe is not None:
                return v_stop, foe
        # where the ego's path leaves SUMO's link (onto another lane after the junction, or
        # another link's internal lane), vehicles on the links there do not yield to it
        extra = self._path_conflicts(lane, to_lane, via)
        if extra:
            t_path = max(t_clear, self._path_time(v, extra[0])) + p.yield_margin_s
            vehicle = sim.vehicle
            for inner, cleared, reaches in extra[2]:
                for other, front in self._on_or_leaving(inner):
                    if other != self.veh_id and front - vehicle.getLength(other) < cleared:
                        if reaches is not None and turn is None and self._passes_before(
                                other, vehicle.getSpeed(other), cleared - front,
                                self._time_in(v, dist + reaches), sim.lane.getMaxSpeed(inner)):
                            continue  # it will have passed before the ego comes into its way
                        return v_stop, other
            entry = extra[3]  # the ego's progress where its front enters the junction
            for foe_lane, conflict, along, terms in extra[1]:
                # each link's own terms where the foe's route is known (`_link_terms`, `_merge_terms`)
                def horizon_of(a: float) -> float:
                    return self._cross_horizon(v, dist, length, entry, a)

                per_link = None if turn is not None or not terms else self._link_table(terms, v, dist, horizon_of)
                if along is None:  # merging onto the ego's lanes: due until it could follow the ego
                    foe = self._foe_coming(foe_lane, conflict, t_path, False, unaware=True, per_link=per_link,
                                           far=turn is not None)
                else:  # crossing only: due until the ego's back has cleared its path
                    horizon = horizon_of(max([along] + [t[0] for t in (terms or {}).values() if t[0] is not None]))
                    foe = self._foe_coming(foe_lane, conflict, horizon, False, unaware=True, follows=False,
                                           per_link=per_link, far=turn is not None)
                if foe is not None:
                    return v_stop, foe
        if direction in _TURNS and lane[0] != ":":  # in a turn the body's front swings out over the lane beside it
            for side_lane in self._outer_lanes(lane, direction):
                side_length = self._lane_len(side_lane)
                for other in sim.lane.getLastStepVehicleIDs(side_lane):
                    o_dist = side_length - sim.vehicle.getLanePosition(other)
                    o_v = sim.vehicle.getSpeed(other)
                    # moving, and level with or behind the ego: it would pass it in the junction
                    if o_v >= _FOE_STANDING_MPS and o_dist >= dist - self.length_m and \
                            o_dist <= 1.2 * o_v * horizon + _FOE_MARGIN_M and not self._side_link_clear(other, via):
                        return v_stop, other
        return None

    def _followers_wait_s(self, v: float, dist: float, lane: str, turn: tuple) -> float:
        """How much longer [s] than its path's own time the multi-point turn `turn` takes for the
        vehicles following the ego on its lane (the ego at speed v, its front `dist` m before
        where it stops for the turn on `lane`): they drive on through the junction once the ego's
        back has left their lane, and at its first cusp the ego waits before reversing until they
        have passed (sim.reversing). Nearest first, _FOLLOWERS_MAX of them, as long as one can
        come within _FOLLOWER_REACH_M of the line, and the way it drives while the ego reverses,
        before the ego would have reversed (at its accel up to its top speed once the ego's back
        is off their lane; until then at the ego's speed at most). Each has passed with its back
        _FOLLOWER_PASS_M past the line no sooner than at its speed, or the ego's set speed where
        that is higher, at most its top speed (a platoon the ego led at 3 m/s keeps about that
        speed through the junction). On game/bs3d the ego had waited 13 s at its cusp for the
        five cars it had led to the junction, off SUMO's lanes across the road back, and a car on
        that road, not due for the turn's own time, drove into it."""
        piece = next(((r0, r1) for r0, r1 in self.reverse_s if r1 > turn[0] and r0 < turn[1]), None)
        if piece is None:
            return 0.0
        vehicle = self.sim.vehicle
        t_release = self._path_time(v, turn[0])  # the ego's back off the followers' lane
        t_cusp = self._path_time(v, piece[0] - self.length_m)  # its front at the cusp
        t_reverse = max(self._path_time(v, piece[1] - self.length_m) - t_cusp, 0.0)
        v_limit, v_set = self.sim.lane.getMaxSpeed(lane), self.params.set_speed_mps
        d_line = dist + turn_stop_back_m(self._lane_width(lane))
        wait, ahead, d_back = t_cusp, self.veh_id, d_line + self.length_m  # d_back: from the line to ahead's back
        for _k in range(_FOLLOWERS_MAX):
            follower, gap = vehicle.getFollower(ahead, _FOLLOWER_LOOK_M)
            if not follower or gap < 0.0:
                break
            d_front = d_back + gap + vehicle.getMinGap(follower)
            accel, factor, v_max = self._terms_of(follower)
            v_top, v_now = min(factor * v_limit, v_max), vehicle.getSpeed(follower)
            d_held = d_front - min(v_now, v) * t_release  # where it is when the ego is off its lane
            t_near = t_release + _time_to_cover(d_held - _FOLLOWER_REACH_M - v_top * t_reverse, v_now, accel, v_top)
            if t_near >= wait + t_reverse:
                break  # it comes after the ego has reversed
            length = vehicle.getLength(follower)
            v_pass = min(max(v_now, v_set), v_top)
            wait = max(wait, t_release + _time_to_cover(d_held + length + _FOLLOWER_PASS_M, v_now, accel, v_pass))
            ahead, d_back = follower, d_front + length
        return wait - t_cusp

    def _link_table(self, terms: dict, v: float, dist: float, horizon_of):
        """`_foe_coming`'s per_link, from `_link_terms` or `_merge_terms` (the ego at speed v,
        `dist` m before its link; horizon_of(along) [s]), as a function that works it out when
        first asked (most steps no vehicle is near enough to ask)."""
        table: dict = {}

        def get() -> dict:
            if not table and terms:
                table.update({k: (None if a is None else horizon_of(a), d_in,
                                  None if reaches is None else (self._time_in(v, dist + reaches), cleared, v_lim),
                                  clear, merges)
                              for k, (a, d_in, reaches, cleared, v_lim, clear, merges) in terms.items()})
            return table
        return get

    def _cross_horizon(self, v: float, dist: float, length: float, entry: float, along: float) -> float:
        """By when [s] the ego's back has cleared a crossing path `along` m along its link's
        internal lane (`length` m, entered `dist` m ahead, at progress `entry`), plus
        yield_margin_s: at its accel up to its set speed, or by its path's own time."""
        return max(self._back_clear_s(v, dist + min(along, length)),
                   self._path_time(v, entry + along)) + self.params.yield_margin_s

    def _clear_s(self, v: float, d: float) -> float:
        """The soonest the ego's back, at speed v, can be past a point d m ahead of its front [s]:
        at its accel up to its set speed, and no sooner than its speed profile takes it there
        (in a sharp turn the profile holds it to 1.3 m/s: it had set off on the soonest time, was
        2 s slower, and stopped in a crossing car's way)."""
        return max(self._back_clear_s(v, d), self._path_time(v, self._s + d))

    def _back_clear_s(self, v: float, d: float) -> float:
        """The soonest the ego's back, at speed v, can be past a point d m ahead of its front [s]:
        at its accel up to its set speed."""
        p = self.params
        return _time_to_cover(d + self.length_m, v, p.accel_mps2, p.set_speed_mps)

    def _time_in(self, v: float, d: float) -> float:
        """The soonest the ego's front, at speed v, can be d m on [s], less yield_margin_s."""
        p = self.params
        return _time_to_cover(d, v, p.accel_mps2, p.set_speed_mps) - p.yield_margin_s

    def _side_link_clear(self, other: str, via: str) -> bool:
        """Whether vehicle `other`'s next link (its internal lanes: the part after a waiting
        point too) keeps its centre line _SIDE_CLEAR_M or more from the ego's body along its
        path through the junction of `via` (`_body_through`): a car on the lane beside that
        turns away from the ego's turn (a left turn beside a right one, game/cross) passes
        nowhere near the body's swing; the ego had stopped for it at the line, on green, and
        then waited out the green for the turns merging onto its lane while it stood."""
        links = self.sim.vehicle.getNextLinks(other)
        inner = links[0][4] if links else ""
        if not inner or not via or internal_lane_junction(inner) != internal_lane_junction(via):
            return False
        return self._clear_of_body(via, [inner] + [on[4] for on in self.sim.lane.getLinks(inner) if on[4]])

    def _on_or_leaving(self, inner: str) -> list[tuple[str, float]]:
        """The vehicles on internal lane `inner` and those whose front has left it for a lane it
        leads to while their back is still on it, each with its front's position along `inner`
        (beyond its length for those). SUMO counts a vehicle on its front's lane only: a car
        leaving a junction with its back still in the ego's way had been let go, and on
        Ingolstadt the ego, in its multi-point turn, drove into its side."""
        lanes, vehicle = self.sim.lane, self.sim.vehicle
        out = [(other, vehicle.getLanePosition(other)) for other in lanes.getLastStepVehicleIDs(inner)] \
            if lanes.getLastStepVehicleNumber(inner) else []
        length = self._lane_len(inner)
        for successor in self._successors(inner):
            if lanes.getLastStepVehicleNumber(successor):
                for other in lanes.getLastStepVehicleIDs(successor):
                    pos = vehicle.getLanePosition(other)
                    if pos >= vehicle.getLength(other) or not self._came_through(other, inner, successor):
                        continue
                    out.append((other, length + pos))
        return out

    def _came_through(self, other: str, inner: str, successor: str) -> bool:
        """Whether vehicle `other`, on `successor` (a lane internal lane `inner` leads to), came
        onto it through `inner`: its route's road before (the one it is on for an internal
        successor) is that of a lane whose link leads through `inner`. Not another internal
        lane onto the same lane: where they merge, a car from a lane that does not cross the
        ego's way lies as near the crossing one (game/square: the ego braked for it at once,
        and the car behind drove into it)."""
        key = ("through", inner)
        roads = self._prio_lanes.get(key)
        if roads is None:
            roads = self._prio_lanes[key] = frozenset(self._edge_of(lane) for lane in self._incoming().get(inner, ()))
        index = self.sim.vehicle.getRouteIndex(other) - (0 if successor[0] == ":" else 1)
        route = self.sim.vehicle.getRoute(other)
        return 0 <= index < len(route) and route[index] in roads

    def _waits_for_ego(self, other: str, crossing: str, via: str, to_lane: str, front: float) -> bool:
        """Whether vehicle `other`, on internal lane `crossing` of the junction the ego (standing)
        waits at, waits for the ego: it has stood for MUTUAL_WAIT_S and its body (along its lane)
        keeps clear of the centre lines of the ego's way on (`via`, its part after a waiting
        point, and `to_lane`'s first _CLEAR_AHEAD_M) by both half widths, _CROSS_MARGIN_M and the
        ego's allowance off its internal lanes (_OFF_LANE_M). Two vehicles from one lane whose
        internal lanes part (a straight one and a left turn's waiting point) each waited for the
        other there until the run ended stuck (game/DRT). `front`: its front's position along
        `crossing` (beyond its end for one leaving it, `_on_or_leaving`)."""
        vehicle, lanes = self.sim.vehicle, self.sim.lane
        if vehicle.getSpeed(other) >= _FOE_STANDING_MPS or vehicle.getWaitingTime(other) < MUTUAL_WAIT_S:
            return False
        key = ("way on", via, to_lane)
        way = self._prio_lanes.get(key)
        if way is None:
            after = self._waiting_point(via, to_lane)
            way = [np.asarray(lanes.getShape(lane), float)[:, :2] for lane in [via] + ([after[4]] if after else [])]
            exit_shape = np.asarray(lanes.getShape(to_lane), float)[:, :2]
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(exit_shape, axis=0).T))])
            way.append(exit_shape[: max(int(np.searchsorted(cum, _CLEAR_AHEAD_M)) + 1, 2)])
            self._prio_lanes[key] = way
        shape = np.asarray(lanes.getShape(crossing), float)[:, :2]
        along = np.linspace(max(front - vehicle.getLength(other), 0.0), front, 10)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shape, axis=0).T))])
        body = np.column_stack([np.interp(along, cum, shape[:, 0]), np.interp(along, cum, shape[:, 1])])
        need = 0.5 * (self._width(self.veh_id) + self._width(other)) + _CROSS_MARGIN_M + _OFF_LANE_M
        return all(float(project_to_polyline(body, line)[0].min()) > need for line in way if len(line) >= 2)

    def _foe_coming(self, foe_lane: str, conflict: tuple[str, ...], horizon: float, has_prio: bool,
                    unaware: bool = False, follows: bool = True, per_link=None, far: bool = False) -> str | None:
        """A vehicle on `foe_lane`, or on the lanes before it within reach, that takes a link
        from it meeting the ego's (its internal lane among `conflict`, `_foe_links`) and reaches
        the junction within `horizon` s (at 1.2 times its speed, plus _FOE_MARGIN_M; one that only
        crosses the ego's path where SUMO does not make it yield, no farther than it can drive
        then at its top speed, `_foe_reach`), unless it
        waits at its own red and can stop there; with `has_prio` (the ego's link has priority)
        only one that can no longer stop. The lanes before a short foe lane are looked along
        (a vehicle two short roads back of a roundabout's entry comes at speed), each vehicle
        there by its route, and so are the lanes beside foe_lane and those before them, for a
        vehicle there that changes lanes to go on (`_lanes_to_change_from`). `unaware`: SUMO does not make the vehicle yield to the ego there
        (`_path_conflicts`): a moving one is taken at _UNAWARE_SPEED_SHARE of its lanes' limit
        at least (it speeds up out of a bend before the junction), and, where it `follows` the
        ego onto their lane, it is due until it can follow at SUMO's secure gap behind it,
        braking to the ego's set speed (one that only crosses the ego's path is due until the
        `horizon`).

        `per_link` (a function giving {index of a link from foe_lane: (horizon [s] or None for `horizon`; how far
        past foe_lane's end a vehicle's front comes into the ego's way [m]; None or (the soonest
        the ego comes into that way, less its margin [s]; how far past foe_lane's end the
        vehicle's front is when its back has cleared it, less its length [m]; the link's lowest
        limit [m/s]); whether the link keeps clear of the ego's body; whether it merges onto the
        ego's lane after the junction)}, `_link_table`): a vehicle whose route
        takes links all named there is due by them: never where they all keep clear of the
        body; else while it reaches the ego's way within their horizon (where none merges onto
        the ego's lane, no farther than it can drive at its top speed, `_foe_reach`), unless, on foe_lane, it
        will have passed before the ego comes into its way (`_passes_before`), as SUMO's
        drivers take a foe's leave time. (`horizon`, the longest, for the others.)

        `far`: the lanes before foe_lane are looked along as far as the horizon reaches at the
        fastest speed (_TURN_UPSTREAM_M at most; else _UPSTREAM_M): a multi-point turn, off
        SUMO's lanes, is seen by no one, and on game/bs3d a car 230 m back drove into one."""
        sim, vehicle = self.sim, self.sim.vehicle
        upstream_m = _UPSTREAM_M
        _lanes, v_limit, on_way = self._lanes_before(foe_lane)
        if unaware and follows:
            v_max = _SPEED_FACTOR_MAX * v_limit
            v_ego = min(self.params.set_speed_mps, v_max)
            horizon += ((v_max * v_max - v_ego * v_ego) / (2.0 * _UNAWARE_DECEL_MPS2) + v_max * _UNAWARE_TAU_S) / max(v_max, 0.1)
        reach = 1.2 * _SPEED_FACTOR_MAX * v_limit * horizon + _FOE_MARGIN_M  # (the due test below at the fastest speed)
        if far and reach > _UPSTREAM_M:
            upstream_m = min(_UPSTREAM_STEP_M * math.ceil(reach / _UPSTREAM_STEP_M), _TURN_UPSTREAM_M)
            on_way = self._lanes_before(foe_lane, upstream_m)[2]
        states = None  # foe_lane's links, asked once for all its foes
        for upstream, offset, beside in self._lanes_to_change_from(foe_lane, upstream_m):
            if offset > reach:
                continue
            ids = sim.lane.getLastStepVehicleIDs(upstream)
            if not ids:
                continue
            length = self._lane_len(upstream)
            for foe in ids:
                if foe == self.veh_id:
                    continue  # (the ego's own lane is among them where its route comes back through a junction)
                if beside and not self._changes_off(foe, beside):
                    continue  # it goes on from the lane beside: no lane change onto foe_lane
                foe_v = v_now = vehicle.getSpeed(foe)
                if unaware and foe_v >= _FOE_STANDING_MPS:
                    foe_v = max(foe_v, _UNAWARE_SPEED_SHARE * v_limit)
                foe_dist = offset + length - vehicle.getLanePosition(foe)
                crossing_only = unaware and not follows  # no farther than it can drive at its top speed

                def ahead(h: float) -> float:
                    far = 1.2 * foe_v * h
                    return min(far, self._foe_reach(foe, v_now, h, on_way.get(upstream, v_limit))) if crossing_only else far

                if foe_dist > ahead(horizon) + _FOE_MARGIN_M:
                    continue
                links = self._foe_links(foe, foe_lane, conflict)
                if links == ():
                    continue  # its route leaves the junction by a link that does not meet the ego's
                table = per_link() if per_link is not None and links else None
                own = [table[k] for k in links] if table and all(k in table for k in links) else None
                if own is not None and all(term[3] for term in own):
                    continue  # its links keep clear of the ego's body (`_clear_of_body`)
                if own is not None and all(term[0] is not None for term in own):
                    # by its own links: their horizon, from where it comes into the ego's way
                    h_own = max(term[0] for term in own)
                    reach_own = ahead(h_own)
                    if not any(term[4] for term in own):  # it only crosses the ego's way: no farther than it can drive
                        reach_own = min(reach_own, self._foe_reach(foe, v_now, h_own, on_way.get(upstream, v_limit)))
                    if foe_dist + min(term[1] for term in own) > reach_own + _FOE_MARGIN_M:
                        continue
                if links is None:
                    held = self._held(foe_lane, conflict)
                else:
                    states = sim.lane.getLinks(foe_lane) if states is None else states
                    held = all(states[k][5] in _STOP_STATES for k in links)
                if held and foe_dist > foe_v * foe_v / (2.0 * vehicle.getDecel(foe)):
                    continue  # it waits at its own red (and can stop there)
                if has_prio:  # the ego's link has priority (G): only a foe that cannot stop is due
                    if foe_v < _FOE_STANDING_MPS or foe_v * foe_v / (2.0 * vehicle.getDecel(foe)) < foe_dist - _FOE_MARGIN_M:
                        continue
                if own is not None and upstream == foe_lane and all(term[2] is not None for term in own):
                    states = sim.lane.getLinks(foe_lane) if states is None else states
                    if all(states[k][5] in _MAJOR_STATES for k in links) and all(
                            self._passes_before(foe, v_now, foe_dist + term[2][1], term[2][0], term[2][2]) for term in own):
                        continue  # it will have passed before the ego comes into its way
                return foe
        return None

    def _foe_reach(self, foe: str, v: float, horizon: float, v_limit: float) -> float:
        """The farthest vehicle `foe`, at speed v, can drive in `horizon` s on lanes whose limit
        is at most v_limit: at its accel up to its top speed there (the limit times its speed
        factor, at most its vType's max speed; SUMO's drivers never exceed either), then at that
        speed (at v where it is already faster). A due test at 1.2 times the speed overrates a
        vehicle already at its top speed by a fifth: `_foe_coming` takes the lesser for a
        vehicle that only crosses the ego's path (unaware of it at a spider's unregulated centre,
        or by links of its own that do not merge onto the ego's lane: on game/bs3d the ego had
        waited for the end of a stream of 7-8 m/s with 9 s gaps, where SUMO's driver took them).
        (Not for a foe whose link merges onto the ego's lanes, nor in a multi-point turn: there
        the fifth is the margin that spares it braking for the ego, one had braked to 3.5 m/s for
        a three-point turn onto its road.)"""
        accel, factor, v_max = self._terms_of(foe)
        return reach_m(v, accel, min(factor * v_limit, v_max), horizon)

    def _terms_of(self, foe: str) -> tuple[float, float, float]:
        """Vehicle `foe`'s accel, speed factor and max speed (asked once)."""
        terms = self._foe_terms.get(foe)
        if terms is None:
            vehicle = self.sim.vehicle
            terms = self._foe_terms[foe] = (vehicle.getAccel(foe), vehicle.getSpeedFactor(foe), vehicle.getMaxSpeed(foe))
        return terms

    def lanes_before(self, lane: str, upstream_m: float = _UPSTREAM_M) -> tuple[tuple[str, float], ...]:
        """`lane` and the lanes leading to it within `upstream_m` of its end, each with the
        distance from its end to lane's end, nearest first (`_lanes_before`)."""
        return self._lanes_before(lane, upstream_m)[0]

    def lane_length(self, lane: str) -> float:
        """The length of `lane` [m] (asked once)."""
        return self._lane_len(lane)

    def _lanes_to_change_from(self, foe_lane: str, upstream_m: float = _UPSTREAM_M
                              ) -> tuple[tuple[str, float, str], ...]:
        """foe_lane's `_lanes_before` within `upstream_m` as (lane, offset, "") and then the
        lanes beside foe_lane on its road with the lanes before them (not among those) as (lane,
        offset, the lane beside): a vehicle there whose route does not go on from that lane
        beside changes lanes, maybe onto foe_lane (on spider6x3 one did, from the road before,
        after the ego had gone in: that road's lane it was on leads to the lane beside only).
        Asked once per foe lane and distance (keyed by the lane alone, a multi-point turn's look
        600 m back had got the 150 m lanes of an earlier ask)."""
        key = ("change from", foe_lane, upstream_m)
        found = self._prio_lanes.get(key)
        if found is None:
            lanes = self._lanes_before(foe_lane, upstream_m)[0]
            found = [(lane, offset, "") for lane, offset in lanes]
            if foe_lane[0] != ":":
                seen = {lane for lane, _ in lanes}
                edge = self._edge_of(foe_lane)
                for i in range(self.sim.edge.getLaneNumber(edge)):
                    beside = f"{edge}_{i}"
                    if beside == foe_lane:
                        continue
                    for lane, offset in self._lanes_before(beside)[0]:
                        if lane not in seen:
                            seen.add(lane)
                            found.append((lane, offset, beside))
            found = self._prio_lanes[key] = tuple(found)
        return found

    def _lanes_before(self, foe_lane: str, upstream_m: float = _UPSTREAM_M
                      ) -> tuple[tuple[tuple[str, float], ...], float, dict[str, float]]:
        """`foe_lane` (offset 0) and the lanes leading to it within `upstream_m` of its end, nearest
        first, each with the distance from its end to foe_lane's end along the shortest way
        between (the lanes' lengths, the internal lanes' too: on `spider6x3` two 22.8 m ring
        junctions had been left out and put a car 46 m nearer than it was, and the ego waited
        at the centre for it); the highest speed limit among them [m/s]; and {lane: the highest
        limit from it on to foe_lane's end}. The internal lanes of the junctions between are
        among them, each with the distance from its end: a vehicle crossing such a junction
        comes too (one on the internal lane before a spider centre's arm was not seen and drove
        into the ego). An internal foe lane: itself only."""
        key = ("before", foe_lane, upstream_m)
        found = self._prio_lanes.get(key)
        if found is None:
            limit_of = self.sim.lane.getMaxSpeed
            to_end = {foe_lane: 0.0}  # lane -> from its end to foe_lane's end, the shortest way [m]
            on_way = {foe_lane: limit_of(foe_lane)}  # lane -> the highest limit from it to foe_lane's end
            if foe_lane[0] != ":":
                incoming, links_of = self._incoming(), self.sim.lane.getLinks
                frontier, done = [(0.0, foe_lane)], set()
                while frontier:  # Dijkstra from foe_lane back along the links
                    offset, lane = heapq.heappop(frontier)
                    if lane in done:
                        continue
                    done.add(lane)
                    reach = offset + self._lane_len(lane)
                    if reach >= upstream_m:
                        continue
                    for before in incoming.get(lane, ()):
                        for link in links_of(before):
                            if link[0] != lane:
                                continue
                            parts = []  # the internal lane, and its part after a waiting point
                            if link[4]:
                                parts = [link[4]] + [after[4] for after in links_of(link[4]) if after[0] == lane and after[4]]
                            end, way = reach, on_way[lane]
                            for part in reversed(parts):
                                way = max(way, limit_of(part))
                                if end < to_end.get(part, math.inf):
                                    to_end[part], on_way[part] = end, way
                                end += self._lane_len(part)
                            if end < to_end.get(before, math.inf):
                                to_end[before], on_way[before] = end, max(way, limit_of(before))
                                heapq.heappush(frontier, (end, before))
            out = sorted(to_end.items(), key=lambda item: item[1])
            found = self._prio_lanes[key] = (tuple(out), max(on_way.values()), on_way)
        return found

    def _incoming(self) -> dict[str, tuple[str, ...]]:
        """For each lane (internal lanes included), the normal lanes whose links lead onto it or
        through it (and each junction's internal lanes, `_junction_lanes`): once per network
        file and process."""
        if self._incoming_lanes is None:
            sim = self.sim
            key = (sim.simulation.getOption("net-file"), sim.lane.getIDCount())
            tables = _INCOMING.get(key)
            if tables is None:
                built: dict[str, list[str]] = {}
                inner: dict[str, list[str]] = {}
                for lane in sim.lane.getIDList():
                    if lane[0] == ":":
                        inner.setdefault(internal_lane_junction(lane), []).append(lane)
                        continue
                    for link in sim.lane.getLinks(lane):
                        built.setdefault(link[0], []).append(lane)
                        if link[4]:
                            built.setdefault(link[4], []).append(lane)
                            for on in sim.lane.getLinks(link[4]):  # the part after a waiting point
                                if on[4]:
                                    built.setdefault(on[4], []).append(lane)
                tables = ({k: tuple(v) for k, v in built.items()}, {k: tuple(v) for k, v in inner.items()})
                _INCOMING.clear()  # one network at a time is kept
                _INCOMING[key] = tables
            self._incoming_lanes, self._junction_lanes = tables
        return self._incoming_lanes

    def internal_lanes(self, junction: str) -> tuple[str, ...]:
        """The internal lanes of `junction` (indexed with `_incoming`'s table)."""
        self._incoming()
        return self._junction_lanes.get(junction, ())

    def _path_conflicts(self, lane: str, to_lane: str, via: str):
        """Where the ego's path through the junction of its link (`lane` to `to_lane` through
        `via`) runs on lanes SUMO's link does not (by the lane track: another link's internal
        lane, or another lane than `to_lane` within the ego's length after the junction, a lane
        change folded into the junction), and where SUMO arbitrates nothing for its link (an
        unregulated junction) the links merging onto its lanes or crossing its internal lanes:
        (progress until which it is there, ((foe lane, its links' internal lanes onto or through
        those lanes, along), ...), ((internal lane, clear), ...), the progress where the ego's
        front enters the junction). SUMO's drivers on those links
        do not know of the ego there. `along` is None for a link that merges onto the ego's lanes
        (its vehicles come up behind the ego) or anywhere the path leaves SUMO's link; for one
        that only crosses `via`, how far along via the ego's front must come before its back has
        cleared that link's path (`_clear_along`). `clear`: the lane position on that internal
        lane past which a vehicle's back has cleared the ego's way (inf: never, a merge). None
        when there are none."""
        if not via or self.lane_track is None:
            return None
        junction = internal_lane_junction(via)
        crossing = self._crossing_ahead(junction)
        if crossing is None:
            return None
        key = ("path", crossing)
        if key in self._prio_lanes:
            return self._prio_lanes[key]
        track = self.lane_track
        ends = [float(x) for x in track.s_start[1:]] + [math.inf]
        own = {via, to_lane}
        after = self._waiting_point(via, to_lane)
        if after is not None:
            own.add(after[4])
        extra, until = [], crossing[1]
        for k, (start, end) in enumerate(zip(track.s_start, ends)):
            name = track.lane_ids[k]
            if end <= crossing[0] or start >= crossing[1] + self.length_m:
                continue
            if start >= crossing[1] and name[0] == ":":
                break  # the next junction
            if name not in own and name != lane and name not in extra:
                extra.append(name)
                until = max(until, min(end, crossing[1] + self.length_m))
        incoming = self._incoming()
        merging, crossing_only = list(extra), []
        ego_inner = [via] + [name for name in extra if name[0] == ":"] + ([after[4]] if after is not None else [])
        if lane[0] != ":" and not self._foe_lanes(lane, to_lane) and not self.sim.lane.getInternalFoes(via):
            # SUMO arbitrates nothing for the ego's link (an unregulated junction): the links
            # merging onto the lanes it takes and those whose internal lanes cross its own
            merging.append(to_lane)
            crossing_only = [name for name in self._crossing_lanes(junction, ego_inner) if name not in own]
        else:  # internal lanes drawn across the ego's, or so near them that two bodies touch,
            # that SUMO makes no foes of them (netconvert lets opposite left turns pass each other;
            # game/bs3d draws two crossing, and two 0.75 m apart)
            # (a link SUMO arbitrates against the ego's by another of its parts is known: the
            # part before a waiting point crosses the ego's way, the one after it is the foe)
            # (SUMO arbitrates an internal foe only where the two links' lanes meet: two links that
            # end side by side on the road after are foes by SUMO's table, and neither yields)
            known = {foe for name in ego_inner if name[0] == ":" for foe in self.sim.lane.getInternalFoes(name)
                     if self._lanes_meet(name, foe)}
            crossing_only = [name for name in self._crossing_lanes(junction, ego_inner, _NON_FOE_NEAR_M,
                                                                   self._body_through(crossing))
                             if name not in own and name != lane and not known.intersection(self._link_parts(name))]
        merge_foes: dict[str, set[str]] = {}
        cross_foes: dict[str, set[str]] = {}
        for targets, foes in ((merging, merge_foes), (crossing_only, cross_foes)):
            for name in dict.fromkeys(targets):
                for before in incoming.get(name, ()):
                    if before == lane:
                        continue
                    for link in self.sim.lane.getLinks(before):
                        if link[0] == name or link[4] == name:
                            foes.setdefault(before, set()).add(link[4])
                        elif link[4]:
                            past = self._waiting_point(link[4], link[0])
                            if past is not None and past[4] == name:  # the part after its waiting point
                                foes.setdefault(before, set()).update((link[4], name))
        merge_inner = {name for links in merge_foes.values() for name in links if name} - own
        then = after[4] if after is not None else ""
        rows: list[tuple[str, tuple[str, ...], float | None, dict | None]] = [
            (before, tuple(sorted(links)), None, None if extra else self._merge_terms(via, then, before, links))
            for before, links in merge_foes.items()]
        for before, links in cross_foes.items():
            links = links - merge_foes.get(before, set())  # a link merging onto the ego's lanes is a merge
            if links:
                along = None if extra else self._clear_along(via, before, tuple(sorted(links)), then)
                terms = None if extra else self._link_terms(via, then, before, links, ego_inner)
                rows.append((before, tuple(sorted(links)), along, terms))
        cross_inner = {name for links in cross_foes.values() for name in links if name} - own - merge_inner
        inner = [(name, math.inf, None) for name in sorted(merge_inner)]
        inner += [(name, math.inf, None) if extra else
                  (name, self._cleared_at(name, ego_inner),
                   None if self._waiting_point(name) is not None else self._ego_reaches(via, then, [name]))
                  for name in sorted(cross_inner)]
        out = (until, tuple(rows), tuple(inner), crossing[0]) if rows else None
        self._prio_lanes[key] = out
        return out

    def _ego_line(self, via: str, then: str) -> tuple[np.ndarray, float, float]:
        """The centre line of internal lane `via` and `then` (its part after a waiting point, or
        ""), their length [m] and the line's own (SUMO's lengths and shapes may differ)."""
        lanes = self.sim.lane
        line = np.asarray(lanes.getShape(via), float)[:, :2]
        length = self._lane_len(via)
        if then:
            line = np.vstack([line, np.asarray(lanes.getShape(then), float)[1:, :2]])
            length += self._lane_len(then)
        return line, length, _polyline_length(line)

    def _ego_reaches(self, via: str, then: str, foe_parts: list[str]) -> float | None:
        """How far along internal lane `via` (and `then`, its part after a waiting point) the
        ego's front first comes within a foe's half width, _CROSS_MARGIN_M and the ego's
        allowance off its lanes (_OFF_LANE_M) of the centre line of one of internal lanes
        `foe_parts` [m of via's length], or None where none crosses it."""
        lanes = self.sim.lane
        ego, length, total = self._ego_line(via, then)
        first = _first_crossing_m(ego, [np.asarray(lanes.getShape(part), float)[:, :2] for part in foe_parts],
                                  0.5 * _FOE_WIDTH_M, _CROSS_MARGIN_M + _OFF_LANE_M)
        return None if first < 0.0 or total <= 0.0 else first * length / total

    def _link_terms(self, via: str, then: str, before: str, links: set[str], ego_inner: list[str]
                    ) -> dict[int, tuple[float, float, float | None, float | None, float, bool, bool]]:
        """For each link from lane `before` (its index into lane.getLinks) whose internal lanes
        (`links` names them) cross the ego's way (`via`, `then`; all its internal lanes
        `ego_inner`), where the two meet: (how far along via the ego's front must come before
        its back has cleared that link's path, `_clear_along`'s for it alone; how far along the
        link's internal lanes a vehicle's front comes before it is in the ego's way (across their
        centre lines the ego's half width, _CROSS_MARGIN_M and the ego's allowance off its lanes,
        _OFF_LANE_M; 0 where they do not cross); how far along via the ego's front first comes
        into that vehicle's way, `_ego_reaches`, and how far past before's end the vehicle's front
        is when its back has cleared the ego's way, less its length (both None where the link's
        lanes do not cross the ego's: it only comes near); the lowest limit on its lanes [m/s];
        whether its lanes keep clear of the ego's body, `_clear_of_body`; whether it merges onto
        the ego's lane after the junction, `_merges`)."""
        lanes = self.sim.lane
        ego, length, total = self._ego_line(via, then)
        mine = [np.asarray(lanes.getShape(name), float)[:, :2] for name in ego_inner]
        half = 0.5 * self._width(self.veh_id)
        out = {}
        for k, path in self._link_paths(before, links):
            shapes = [np.asarray(lanes.getShape(part), float)[:, :2] for part in path]
            crossed = _last_crossing_m(ego, shapes, 0.5 * _FOE_WIDTH_M, _CROSS_MARGIN_M) if total > 0.0 else -1.0
            along = length if crossed < 0.0 else min(length, crossed * length / total)
            foe_line = np.vstack([shapes[0]] + [shape[1:] for shape in shapes[1:]])
            foe_total, foe_length = _polyline_length(foe_line), sum(self._lane_len(part) for part in path)
            entered = _first_crossing_m(foe_line, mine, half, _CROSS_MARGIN_M + _OFF_LANE_M) if foe_total > 0.0 else -1.0
            d_in = 0.0 if entered < 0.0 else entered * foe_length / foe_total
            offsets = np.cumsum([0.0] + [self._lane_len(part) for part in path[:-1]])
            ats = [off + at for off, part in zip(offsets, path) if (at := self._cleared_at(part, ego_inner)) < math.inf]
            cleared = max(ats, default=math.inf)  # (the farthest part that crosses the ego's lanes)
            reaches = self._ego_reaches(via, then, path)
            if reaches is None or cleared == math.inf or len(path) > 1:  # (or it may stop at a waiting point)
                reaches = cleared = None
            out[k] = (along, d_in, reaches, cleared, min(lanes.getMaxSpeed(part) for part in path),
                      self._clear_of_body(via, path), self._merges(then or via, path[-1]))
        return out

    def _merges(self, inner: str, foe_inner: str) -> bool:
        """Whether the links of internal lanes `inner` (the ego's) and `foe_inner` lead onto one
        lane after the junction."""
        return bool(self._lanes_after(inner) & self._lanes_after(foe_inner))

    def _lanes_after(self, inner: str) -> set[str]:
        """The lanes after the junction that internal lane `inner` leads onto (through its part
        after a waiting point too)."""
        lanes, out, todo = self.sim.lane, set(), [inner]
        while todo:
            for link in lanes.getLinks(todo.pop()):
                if link[0][0] == ":":
                    todo.append(link[0])
                else:
                    out.add(link[0])
        return out

    def _clear_of_body(self, via: str, path: list[str]) -> bool:
        """Whether the centre lines of internal lanes `path` (a link's) keep _SIDE_CLEAR_M or more
        from the ego's body along its path through the junction of `via` (`_body_through`):
        a link SUMO makes the ego's foe that comes no nearer than that (a straight one onto the
        lane beside the ego's after a spider ring's left turn, 3.2 m from it, had kept the ego
        waiting for 73 s) meets the ego nowhere. False without the body."""
        crossing = self._crossing_ahead(internal_lane_junction(via)) if self.body_along is not None else None
        if crossing is None:
            return False
        key = ("clear of body", crossing, tuple(path))
        clear = self._prio_lanes.get(key)
        if clear is None:
            lanes = self.sim.lane
            points = np.vstack([densified(np.asarray(lanes.getShape(part), float)[:, :2], _NEAR_STEP_M) for part in path])
            centres, headings = self._body_through(crossing)
            gap = distance_to_bodies(points, centres, headings, self.length_m, self._width(self.veh_id))
            clear = self._prio_lanes[key] = bool(float(gap.min()) >= _SIDE_CLEAR_M)
        return clear

    def _link_paths(self, before: str, links: set[str]):
        """(index into lane.getLinks, its internal lanes: the part after a waiting point too) of
        each link from lane `before` whose internal lanes `links` names."""
        lanes = self.sim.lane
        for k, link in enumerate(lanes.getLinks(before)):
            if link[4]:
                path = [link[4]] + [on[4] for on in lanes.getLinks(link[4]) if on[4]]
                if links.intersection(path):
                    yield k, path

    def _merge_terms(self, via: str, then: str, before: str, links: set[str]
                     ) -> dict[int, tuple[None, float, float | None, float, float, bool, bool]]:
        """For each link from lane `before` (its index into lane.getLinks) whose internal lanes
        (`links` names them) merge onto the ego's lanes after `via` (and `then`), `_link_terms`'
        row without a horizon of its own (None: a merging vehicle is due until it could follow
        the ego), with 0 for where it comes into the ego's way and True for merging: how far along via the ego's
        front first comes within both half widths, _CROSS_MARGIN_M and the ego's allowance off
        its lanes (_OFF_LANE_M) of the link's centre line (None: nowhere), and how far past
        before's end a vehicle's front is at the link's end (its back is then on the ego's
        lane ahead of it, less its length)."""
        lanes = self.sim.lane
        out = {}
        for k, path in self._link_paths(before, links):
            foe_line = np.vstack([np.asarray(lanes.getShape(part), float)[:, :2] for part in path])
            reaches = self._ego_nears(via, then, foe_line) if len(path) == 1 else None
            out[k] = (None, 0.0, reaches, sum(self._lane_len(part) for part in path),
                      min(lanes.getMaxSpeed(part) for part in path), False, True)
        return out

    def _ego_nears(self, via: str, then: str, foe_line: np.ndarray) -> float | None:
        """How far along internal lane `via` (and `then`) the ego's front first comes within both
        half widths, _CROSS_MARGIN_M and the ego's allowance off its lanes (_OFF_LANE_M) of
        polyline `foe_line` (a link merging onto the ego's lane) [m of via's length], or None."""
        ego, length, total = self._ego_line(via, then)
        if total <= 0.0:
            return None
        near = 0.5 * (self._width(self.veh_id) + _FOE_WIDTH_M) + _CROSS_MARGIN_M + _OFF_LANE_M
        points = densified(ego, _NEAR_STEP_M)
        hit = np.flatnonzero(project_to_polyline(points, foe_line)[0] < near)
        if not len(hit):
            return None
        return float(np.hypot(*np.diff(points[: hit[0] + 1], axis=0).T).sum()) * length / total

    def _passes_before(self, foe: str, v: float, d_clear: float, t_in: float, v_lim: float) -> bool:
        """Whether vehicle `foe`, at speed v, has cleared the ego's way (its front d_clear m on,
        and its length) before the ego could come into it, `t_in` s from now (its margin taken
        off): at _LAG_SPEED_SHARE of its speed, or of its way's limit `v_lim` times its speed
        factor where that is lower, with no leader to slow it within _LAG_LEADER_M beyond. As
        SUMO's drivers take a foe's leave time: the ego sets off behind a foe that will have
        passed, and waits only for those that come while it is in their way."""
        if t_in <= 0.0 or v < _LAG_MIN_MPS:
            return False
        vehicle = self.sim.vehicle
        need = d_clear + vehicle.getLength(foe)
        v_low = _LAG_SPEED_SHARE * min(v, self._terms_of(foe)[1] * v_lim)
        if v_low <= 0.0 or need > v_low * t_in:
            return False
        leader = vehicle.getLeader(foe, need + _LAG_LEADER_M)
        return not (leader and leader[0])

    def _lanes_meet(self, inner: str, foe: str) -> bool:
        """Whether the centre lines of internal lane `inner` and of one of the parts of internal
        lane `foe`'s link (`_link_parts`) cross, or start or end within _SHARED_END_M of one
        another (they part from one lane or merge into one): where they do not, SUMO finds no
        place where the links meet, and its drivers on them yield to neither (on a spider ring's
        junction a right turn onto the road's right lane and a turn onto its left one, foes by
        SUMO's table: the ego's body, turning wider than the tight internal lane, met a car on
        the other). Asked once per crossing: `_path_conflicts` keeps its answer."""
        lanes = self.sim.lane
        mine = np.asarray(lanes.getShape(inner), float)[:, :2]
        for part in self._link_parts(foe):
            other = np.asarray(lanes.getShape(part), float)[:, :2]
            apart = min(float(np.hypot(*(mine[0] - other[0]))), float(np.hypot(*(mine[-1] - other[-1]))))
            if apart <= _SHARED_END_M or _polylines_cross(mine, other):
                return True
        return False

    def _link_parts(self, inner: str) -> tuple[str, ...]:
        """The internal lanes of the link internal lane `inner` is on: itself, and the part
        after its waiting point or the part before it."""
        key = ("parts", inner)
        parts = self._prio_lanes.get(key)
        if parts is None:
            lanes = self.sim.lane
            after = [link[4] for link in lanes.getLinks(inner) if link[4]]
            # the part before it: the via of a normal lane's link whose waiting point leads onto it
            before = [link[4] for lane in self._incoming().get(inner, ()) for link in lanes.getLinks(lane)
                      if link[4] and link[4] != inner and inner in (on[4] for on in lanes.getLinks(link[4]))]
            parts = self._prio_lanes[key] = (inner, *after, *before)
        return parts

    def _past_ego_way(self, other: str, crossing: str, via: str, front: float | None = None) -> bool:
        """Whether vehicle `other`, on internal lane `crossing`, has its back past where that lane
        clears the ego's link (`via` and its other part, `_cleared_at`), moving: it drives on away from
        the ego's way, and the ego need not wait until it has left the junction (on game/bs3d
        the ego stood 1.5 s longer each time a car crossed in front of it). Never where the lanes'
        centre lines do not cross, where `crossing` parts from the ego's lane (a car standing on
        the straight beside a left turn), or where its part after a waiting point crosses the
        ego's way again. `front`: its front's position along `crossing` (as `_waits_for_ego`'s; its
        lane position without)."""
        key = ("cleared", crossing, via)
        at = self._prio_lanes.get(key)
        if at is None:
            lanes = self.sim.lane
            ego_inner = list(self._link_parts(via))
            at = self._cleared_at(crossing, ego_inner)  # (inf where the centre lines do not cross)
            start = np.asarray(lanes.getShape(crossing)[0][:2], float)
            if any(float(np.hypot(*(start - lanes.getShape(name)[0][:2]))) < _SHARED_END_M for name in ego_inner):
                at = math.inf  # it parts from the ego's lane (its body beside the ego's turn)
            if any(self._cleared_at(link[4], ego_inner) < math.inf for link in lanes.getLinks(crossing) if link[4]):
                at = math.inf  # its part after a waiting point crosses the ego's way again
            self._prio_lanes[key] = at
        vehicle = self.sim.vehicle
        front = vehicle.getLanePosition(other) if front is None else front
        return vehicle.getSpeed(other) >= _FOE_STANDING_MPS and front - vehicle.getLength(other) >= at

    def _cleared_at(self, inner: str, ego_inner: list[str]) -> float:
        """The lane position on internal lane `inner` past which a vehicle's back has cleared the
        centre lines of the ego's internal lanes `ego_inner` by the ego's half width (across
        them), _CROSS_MARGIN_M and the ego's allowance off its lanes (_OFF_LANE_M): the last
        crossing. inf where they do not cross."""
        lanes = self.sim.lane
        other = np.asarray(lanes.getShape(inner), float)[:, :2]
        total = _polyline_length(other)
        if total <= 0.0:
            return math.inf
        last = _last_crossing_m(other, [np.asarray(lanes.getShape(name), float)[:, :2] for name in ego_inner],
                                0.5 * self._width(self.veh_id), _CROSS_MARGIN_M + _OFF_LANE_M)
        return math.inf if last < 0.0 else last * self._lane_len(inner) / total

    def _crossing_lanes(self, junction: str, ego_inner: list[str], near_m: float = 0.0, body=None) -> list[str]:
        """The internal lanes of `junction` whose centre lines cross one of `ego_inner`'s, or, with
        `near_m`, come nearer to one than that away from their ends (where a lane from the same
        lane parts from it or one merges into the same lane), or, with `body` (the ego's body
        along its path through the junction: centres, headings), come nearer than _BODY_NEAR_M
        to it there, unless they part from or merge into the ego's lanes (fokr_bs's junction 38:
        a right turn's front swung 1.85 m out over its internal lane, onto the turn from the lane
        beside, and drove into a car standing there)."""
        lanes = self.sim.lane
        mine = [np.asarray(lanes.getShape(name), float)[:, :2] for name in ego_inner]
        starts, finishes = np.array([line[0] for line in mine]), np.array([line[-1] for line in mine])
        ends = np.vstack([starts, finishes])
        out = []
        for name in self.internal_lanes(junction):
            if name not in ego_inner:
                shape = np.asarray(lanes.getShape(name), float)[:, :2]
                if any(_polylines_cross(shape, other) for other in mine):
                    out.append(name)
                    continue
                if near_m <= 0.0:
                    continue
                points = densified(shape, _NEAR_STEP_M)
                away = np.hypot(*(points[:, None, :] - ends[None, :, :]).transpose(2, 0, 1)).min(axis=1) > near_m
                if away.any() and any(float(project_to_polyline(points[away], other)[0].min()) < near_m
                                      for other in mine):
                    out.append(name)
                elif body is not None and away.any() \
                        and np.hypot(*(starts - shape[0]).T).min() > _SHARED_END_M \
                        and np.hypot(*(finishes - shape[-1]).T).min() > _SHARED_END_M:
                    centres, headings = body
                    gap = distance_to_bodies(points[away], centres, headings, self.length_m, self._width(self.veh_id))
                    if float(gap.min()) < _BODY_NEAR_M:
                        out.append(name)
        return out

    def _crossing_ahead(self, junction: str) -> tuple[float, float, str] | None:
        """The junction crossing (`_crossings`) of `junction` the ego has not left yet, or None."""
        return next((c for c in self._crossings() if c[2] == junction and c[1] > self._s), None)

    def _body_through(self, crossing: tuple[float, float, str]):
        """The ego's body (centres, headings: `body_along`) every _BODY_STEP_M of its progress
        from where its front enters the junction of `crossing` until its back has left it; None
        without `body_along`. Worked out once per crossing."""
        if self.body_along is None:
            return None
        key = ("body", crossing)
        body = self._prio_lanes.get(key)
        if body is None:
            body = self._prio_lanes[key] = self.body_along(np.arange(crossing[0], crossing[1] + self.length_m, _BODY_STEP_M))
        return body

    def _crossings(self) -> tuple[tuple[float, float, str], ...]:
        """(entry, exit, junction) of each junction crossing of the path: the ego's progress where
        its front first enters the junction's internal lanes and where it leaves them for the
        last time (back on them within _JUNCTION_REENTRY_M of leaving them is the same
        crossing), by the lane track. Worked out once."""
        if self._all_crossings is not None:
            return self._all_crossings
        track, crossings = self.lane_track, []
        if track is not None:
            lanes, starts = track.lane_ids, [float(x) for x in track.s_start] + [math.inf]
            for k, lane in enumerate(lanes):
                if lane[0] != ":":
                    continue
                junction = internal_lane_junction(lane)
                if crossings and crossings[-1][2] == junction and starts[k] - crossings[-1][1] <= _JUNCTION_REENTRY_M:
                    crossings[-1] = (crossings[-1][0], starts[k + 1], junction)
                else:
                    crossings.append((starts[k], starts[k + 1], junction))
        self._all_crossings = tuple(crossings)
        return self._all_crossings

    def junction_crossings(self) -> tuple[tuple[float, float, str], ...]:
        """(entry, exit, junction) of each junction crossing of the path (`_crossings`)."""
        return self._crossings()

    def turn_crossings(self) -> tuple[tuple[float, float, str], ...]:
        """The junction crossings (`_crossings`) a reverse piece (`reverse_s`) lies in, or
        begins within TURN_CUSP_AFTER_M after (the last crossing entered before its cusp): the
        multi-point turns through a junction. A dead end's junction is small: there the lane
        track has the front on the road back's lanes at the cusp, the body across that road's
        start (game/hiking, fokr_bs_demo), and the cars following the ego into the dead end
        turned round through its body there."""
        if self._turns is None:
            turns, crossings = set(), self._crossings()
            for r0, r1 in self.reverse_s:
                turns.update(c for c in crossings if r0 < c[1] and r1 > c[0])
                before = [c for c in crossings if c[0] <= r0]
                if before and r0 < before[-1][1] + TURN_CUSP_AFTER_M:
                    turns.add(before[-1])
            self._turns = tuple(c for c in crossings if c in turns)
        return self._turns

    def turn_end_s(self, turn: tuple[float, float, str]) -> float:
        """The progress where multi-point turn `turn` (`turn_crossings`) ends: its junction's
        exit, or the end of its last reverse piece where that lies beyond (at a dead end)."""
        return max([turn[1]] + [r1 for r0, r1 in self.reverse_s if turn[0] < r1 and r0 < turn[1] + TURN_CUSP_AFTER_M])

    def _turn_light_speed(self, v: float, dist: float, back: float, turn: tuple[float, float, str],
                          tls: str, index: int) -> float:
        """The speed for multi-point turn `turn` through a light's junction on green, `dist` m
        before its line, stopping `back` m before it (`_turn_entering`): the stop speed there while the green left (its
        programme's phases on from now, `_green_left_s`) is shorter than the turn takes to end
        (`turn_end_s`) plus yield_margin_s (to be over the line, where the link has no foes:
        `_light_has_foes`), unless it saw the green begin within _GREEN_START_S
        (no later green is longer: a turn longer than the green would wait for good); inf once
        it cannot stop before the line at its decel (committed).
        A three-point turn on game/square set off from its stop 0.9 s before the light turned
        yellow; it stopped for the yellow as hard as it could, and the car behind drove into it."""
        p = self.params
        brake = v * v / (2.0 * p.decel_mps2)
        if dist - LINE_STOP_BACK_M < brake:
            return math.inf
        since = self.sim.simulation.getTime() - self._light_closed_at.get((tls, index), -math.inf)
        # (where the light's red gives no foe its green, until the front is over the line)
        need = self._path_time(v, self.turn_end_s(turn) if self._light_has_foes(tls, index) else turn[0] - self.length_m)
        if since <= _GREEN_START_S or self._green_left_s(tls, index) >= need + p.yield_margin_s:
            return math.inf  # (a turn longer than any green sets off as one begins)
        # (a little past that stop, at its decel, where it has set off from it: before the line still)
        return self.sim.vehicle.getStopSpeed(self.veh_id, v, max(dist - back, brake))

    def _light_has_foes(self, tls: str, index: int) -> bool:
        """Whether a link light `tls` controls by `index` has foes (SUMO's foe lanes or internal
        foes): a light at a dead end (game/square's fringe) controls one link no one crosses."""
        key = ("light foes", tls, index)
        found = self._prio_lanes.get(key)
        if found is None:
            lanes, links = self.sim.lane, self.sim.trafficlight.getControlledLinks(tls)
            found = self._prio_lanes[key] = (any(lanes.getFoes(a, b) or (via and lanes.getInternalFoes(via))
                                                 for a, b, via in links[index]) if index < len(links) else True,)
        return found[0]

    def _green_left_s(self, tls: str, index: int) -> float:
        """How long light `tls` keeps its link `index` open (neither red nor yellow) from now
        [s]: to the end of the current phase, and on through the programme's next phases (at
        their least duration) while they keep it open; inf where every phase does."""
        light, sim = self.sim.trafficlight, self.sim
        program = light.getProgram(tls)
        key = ("program", tls, program)
        phases = self._prio_lanes.get(key)
        if phases is None:
            logic = next((lg for lg in light.getAllProgramLogics(tls) if lg.programID == program), None)
            phases = self._prio_lanes[key] = tuple(
                (ph.state, min(ph.minDur, ph.duration) if ph.minDur > 0 else ph.duration) for ph in (logic.phases if logic else ()))
        left = light.getNextSwitch(tls) - sim.simulation.getTime()
        k = light.getPhase(tls)
        for step in range(1, len(phases) + 1):
            state, duration = phases[(k + step) % len(phases)]
            if index >= len(state) or state[index] in _HOLD_STATES:
                return left
            left += duration
        return math.inf

    def _turn_stop_back(self, dist: float, lane: str) -> float:
        """How far before a stop line `dist` m ahead of the ego on `lane` it stops:
        `turn_stop_back_m` where a multi-point turn enters that line's junction, else 0."""
        entering = self._turn_entering(dist, lane)
        return entering[0] if entering is not None else 0.0

    def _turn_entering(self, dist: float, lane: str) -> tuple[float, tuple[float, float, str]] | None:
        """(how far before the line it stops, the turn) where a multi-point turn enters the
        junction of the stop line `dist` m ahead of the ego on `lane` (its entry by the lane
        track within _TURN_AHEAD_SLACK_M of the line), else None."""
        if not self.reverse_s or not lane:
            return None
        back = turn_stop_back_m(self._lane_width(lane))
        turn = self._turn_ahead(dist + back + _TURN_AHEAD_SLACK_M)
        if turn is None or turn[0] - self._s < dist - _TURN_AHEAD_SLACK_M:
            return None
        return back, turn

    def _turn_ahead(self, within: float) -> tuple[float, float, str] | None:
        """The multi-point turn through a junction the ego is in, or whose entry lies within
        `within` metres ahead of its progress, or None."""
        s = self._s
        for crossing in self.turn_crossings():
            if crossing[1] > s:
                return crossing if crossing[0] <= s + within else None
        return None

    def _path_time(self, v: float, s_front: float) -> float:
        """The time the ego takes from its progress now until its back is past progress
        `s_front` of the front (its length beyond), by the speed profile (0 without one), starting
        from speed v (plus the lag of reaching the profile's speed at the ego's acceleration)."""
        profile = self.profile
        if profile is None:
            return 0.0
        s = self._s
        v_prof = profile.at(s)
        lag = (v_prof - v) ** 2 / (2.0 * self.params.accel_mps2 * v_prof) if v < v_prof else 0.0
        return profile.time_s(s, s_front + self.length_m) + lag

    def _outer_lanes(self, lane: str, direction: str) -> tuple[str, ...]:
        """The lane beside `lane` on the outside of a turn (left of a right turn, right of a
        left turn), if the edge has one."""
        key = (lane, direction)
        out = self._side_lanes.get(key)
        if out is None:
            edge, index = lane.rsplit("_", 1)
            i = int(index) + (1 if direction in "rR" else -1)
            out = self._side_lanes[key] = (f"{edge}_{i}",) if 0 <= i < self.sim.edge.getLaneNumber(edge) else ()
        return out

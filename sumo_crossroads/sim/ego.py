"""The ego vehicle inside a user's own libsumo / traci loop: each `step()` picks a safe speed from
SUMO's knowledge, asks its driver for the next state and places the ego with moveToXY."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from traci import constants as tc

from ..errors import SimulationError
from ..control.vehicle import VehicleParams
from ..geometry.polyline import densified, nearest_point, project_to_polyline
from .placement import front_bumper_scalar
from .reversing import ReverseWatch
from .contact import BodyContacts, body_corners, distance_to_bodies, place_blocker
from .safety import LongitudinalSafety, SpeedParams
from .sumo import FCD_DEVICE_PARAM, internal_lane_junction, traci_errors

KEEP_ROUTE = 3  # moveToXY: map onto the ego's own route only (1) and keep the exact position (2)
TRAJECTORY_FIELDS = ("t", "x", "y", "theta", "s", "v", "phi")
REVERSE_STOP_BEFORE_M = 0.3  # waiting to reverse, the ego stops this far before the cusp
STANDING_MPS = 0.05  # slower than this counts as standing (time stopped by reason)
PROGRESS_M = 0.5  # progress along the path that counts as moving on (stuck detection)
STUCK_AT_LIGHT_FACTOR = 5.0  # waiting at a red light counts as stuck only after 5 x stuck_after_s
TELEPORT_GUARD_S = 1.0  # the ego's run ends this long before SUMO's waiting time of it reaches --time-to-teleport [s]
SUMO_HALTING_MPS = 0.1  # SUMO counts a vehicle's waiting time while it is slower than this [m/s]
DEPART_STOP_MARGIN_M = 1.0  # the departure speed leaves room to stop this far before the lane's end
TURNAROUND_REVEAL_M = 20.0  # SUMO is given the road after a turnaround this far before the front leaves the road before [m]
ROUTE_BEHIND_M = 20.0  # SUMO's route holds at least this much of the road passed (the body's lanes, a reverse) [m]
ROUTE_RETRY_M = 1.0  # a route SUMO refused is set again after this much progress (or on the next edge) [m]
ROUTE_CHECK_M = 5.0  # SUMO's route index of the ego is asked only this near a change of edge along its lane track [m]
ROUTE_NEAR_MARGIN_M = 1.0  # a later edge whose lanes come within both half widths and this of the ego's edge's is held back [m]
TURNAROUND_AFTER_M = 10.0  # a turnaround's lane positions are watched this far past the front's last entry to the road after it [m]
LEAP_SLACK_M = 1.0  # SUMO's lane position of the front this much further along the route than the front moved is a leap [m]
JUNCTION_LEAP_WATCH_M = 10.0  # a junction where SUMO's lane position leaps is watched this far around the leap [m]
JUNCTION_LEAP_NEAR_M = 1.0  # there the front is placed first on the furthest lane it is within this much of beyond half its width [m]
MATCH_MARGIN_M = 0.05  # SUMO is given a front this much nearer to the ego's internal lane than to another of its junction's route lanes [m]
MATCH_SHARES = (0.75, 0.5, 0.25, 0.0)  # the shares of the front's offset from that lane tried, in turn, to get there
MATCH_ROAD_MARGIN_M = 0.2  # and an offset from it this much within SUMO's limit for a vehicle on the road [m]
MATCH_MAX_M = 1.0  # the point is moved no further than this [m]
HOLD_BACK_M = 0.3  # through a multi-point turn's junction SUMO's picture of the ego waits this far before its lane's end [m]
HOLD_LOOK_IN_M = 5.0  # a junction no one arbitrates may be held from the front this far before it [m]
HOLD_END_M = 0.05  # its picture comes to a stop this far before its lane's end at the latest [m]
HOLD_CLEAR_M = 1.5  # until its body is this far from the ways of that lane's other links [m]
HOLD_LOOK_M = 150.0  # a vehicle coming for the road after the turn is looked for this far back [m]
HOLD_REACT_S = 1.0  # it ends the hold once it is as near as it brakes, plus this much of its speed [s]
HOLD_MARGIN_M = 10.0  # and this [m]
_HOLD_STEP_M = 0.25


@dataclass(slots=True)
class EgoState:
    """Guiding point x, y [m] (the driver model's reference point: midway between the axles for
    the paper's model, the middle of the rear axle otherwise), yaw theta [rad], progress s along
    the path [m], steering phi [rad]. A plain value: drivers return a new one each period rather
    than change one (not frozen: one is built per ego and period, and a frozen dataclass takes
    five times as long to build)."""

    x: float
    y: float
    theta: float
    s: float
    phi: float = 0.0


class Driver(Protocol):
    """What the ego asks each step for its next state: a path tracker plus the vehicle model
    integrated over one period (the MPC driver), or `PathFollower` (perfect tracking)."""

    length: float  # path length [m]: the ego has arrived when its state's s reaches it
    lane_changes: tuple  # (s_start, s_end, side) of each lane change, side +1 left / -1 right; may be ()
    # optional: front_offset_m, from the guiding point forward to the front bumper [m] (without
    # it, the body's: the guiding point is the middle of the rear axle), and path_front_offset_m,
    # from the point that follows the path to it (without it, front_offset_m)

    def start(self) -> EgoState: ...

    def step(self, state: EgoState, v: float, dt: float) -> EgoState: ...


class PathFollower:
    """Perfect tracking: the guiding point exactly on the path at progress s + v dt, yaw = the
    path's tangent (rear-axle reference). `path` needs `length` and `evaluate(s) -> (x, y,
    theta, kappa)` over an array of s, as geometry.Path has."""

    def __init__(self, path, lane_changes=()):
        self.path = path
        self.length = float(path.length)
        self.lane_changes = tuple(lane_changes)

    def _at(self, s: float) -> EgoState:
        x, y, theta, _kappa = self.path.evaluate(np.array([s]))
        return EgoState(float(x[0]), float(y[0]), float(theta[0]), s)

    def start(self) -> EgoState:
        return self._at(0.0)

    def step(self, state: EgoState, v: float, dt: float) -> EgoState:
        return self._at(min(state.s + v * dt, self.length))


class EgoVehicle:
    """One externally driven ego in a running simulation `sim` (the libsumo module or a traci
    Connection). Construct it between simulation steps; then call `step()` once after every
    `sim.simulationStep()` of the user's loop. It adds the vType `type_id` (once per simulation)
    and the vehicle `veh_id` with the full route `route_edges`, and places it at the driver's
    start. `step()` returns False once the ego has arrived (its front bumper at the end of the path,
    s >= driver.length - the front offset, as SUMO's vehicles arrive) and left SUMO.

    Insertion is SUMO's own: the ego is added at its departure lane and position (the driver's
    start, or `depart_lane` / `depart_pos`) with its departure speed, and SUMO inserts it only
    when that lane has the gap its insertion check requires (leader and follower). Until then
    `step()` waits (`departed` False); `insertion_delay_s` is the wait. `lane_track` (a
    sim.lanes_along.LaneTrack of the path) names the SUMO lane of every point of the path: the
    lane-change gap check then also sees the target lane of a change on a road not reached yet.

    Through a junction a multi-point turn sweeps beyond SUMO's lanes, where SUMO's drivers see no
    one: there SUMO is shown the ego standing at the end of the lane it came on, and the vehicles
    following it stop behind it, until its body has left their ways (`_turn_holds`). So too at a
    junction where SUMO makes no one yield to the ego's link (unregulated), when a vehicle
    behind it will leave its lane by another link: SUMO's drivers see a leader on their own
    lanes only; and at a dead end while a vehicle follows it in, until the turn's end. SUMO's
    outputs of the ego (fcd-output, the SSM device) show it waiting there meanwhile;
    trajectory.csv and the body checks have it where it is.

    `stopped_s` is the time spent standing by reason (insertion, light, leader, yield, gap,
    reverse: a vehicle within reach behind where a multi-point turn reverses, see sim.reversing),
    `stop_foes` the vehicles behind each. When the ego makes no progress for `stuck_after_s`
    (None: never; at a red light five times that), `step()` ends it: it is removed from SUMO and
    `stuck` says why ("deadlock" when the vehicle it waits for stands as well) and which limit
    applied. Where SUMO teleports vehicles that wait too long (its --time-to-teleport, read from
    the running SUMO), the ego waits behind a standing leader at least that long, as SUMO's drivers
    do: SUMO clears a gridlock ahead by teleporting its head. SUMO must never teleport the ego
    itself, so its run ends as stuck 1 s before SUMO's waiting time of it reaches that time,
    whatever `stuck_after_s` says.

    `speed_profile` (a sim.speed_profile.SpeedProfile of the driver's path), when given, caps the
    speed along the path (the safety layer lowers it further for traffic); the ego departs at its
    speed at s = 0 unless `depart_speed` says otherwise. `ssm` gives the ego SUMO's SSM device
    (start SUMO with --device.ssm.file to say where it writes). `body_contacts.contacts` lists
    the overlaps of the ego's body with another vehicle's inside junctions (sim.contact), which
    SUMO's collision check may not see (an unregulated junction's internal lanes are no foes)."""

    def __init__(
        self,
        sim,
        veh_id: str,
        route_edges: Sequence[str],
        driver: Driver,
        *,
        body: VehicleParams = VehicleParams(),
        speed: SpeedParams = SpeedParams(),
        depart_speed: float | None = None,
        type_id: str = "ego",
        color: tuple[int, int, int, int] = (220, 30, 30, 255),
        lane_track=None,
        depart_lane: int | None = None,
        depart_pos: float | None = None,
        stuck_after_s: float | None = 120.0,
        speed_profile=None,
        ssm: bool = False,
    ):
        self.sim = sim
        self.veh_id = veh_id
        self.route_edges = tuple(route_edges)
        self.driver = driver
        self.body = body
        self.params = speed
        # from the driver's guiding point (its model's reference point) to the front bumper
        self.front_offset_m = float(getattr(driver, "front_offset_m", body.front_bumper_offset_m))
        # from the path's point at the ego's progress s to the front bumper (the rear axle's on a
        # multi-point turn: MpcDriver.path_front_offset_m)
        self.path_front_offset_m = float(getattr(driver, "path_front_offset_m", self.front_offset_m))
        self._s_arrive = max(float(driver.length) - self.path_front_offset_m, 0.0) - 1e-9
        self.dt = float(sim.simulation.getDeltaT())
        self._errors = traci_errors(sim)
        self.safety = LongitudinalSafety(sim, veh_id, speed, body.length_m)
        self.safety.profile = speed_profile
        if depart_speed is None:
            depart_speed = speed.set_speed_mps if speed_profile is None else min(speed.set_speed_mps, speed_profile.at(0.0))
        self.v = float(depart_speed)
        if not (math.isfinite(self.v) and self.v >= 0):
            raise ValueError(f"depart speed must be a finite number >= 0 m/s, got {depart_speed!r}")
        if not self.route_edges:
            raise ValueError("the ego needs a route of at least one edge")
        self.arrived = False
        self.departed = False
        self._log: list[tuple[float, ...]] = []
        self.state = driver.start()
        self._lane_changes = tuple(getattr(driver, "lane_changes", ()))
        self._t_placed = math.nan
        self.lane_track = lane_track
        self.safety.lane_track = lane_track
        path = getattr(driver, "path", None)
        if path is not None:
            self.safety.body_along = self._body_along
        self.reverse_watch = ReverseWatch(sim, veh_id, path, self.path_front_offset_m,
                                          body.length_m, body.width_m, lane_track)
        self.safety.reverse_s = tuple((span[0], span[1]) for span in self.reverse_watch.spans)
        self._holds = self._turn_holds()
        self.safety.held_turns = frozenset(h[0] for h in self._holds if h[4])
        self._held = False  # the last placement was held (`_hold_at`)
        self._released: set[int] = set()  # the holds ended early (`_coming_after`) or not begun
        self._engaged: set[int] = set()  # the holds of unarbitrated junctions decided (`_hold_at`)
        self._held_v = 0.0  # and the speed SUMO was told then
        self._held_pos = 0.0  # and the lane position
        # overlaps of its body with others' that SUMO's collision check does not see
        self.body_contacts = BodyContacts(sim, veh_id, body.length_m, body.width_m, self.safety.internal_lanes)
        self.stopped_s: dict[str, float] = {}
        self.stop_foes: dict[str, set[str]] = {}
        if stuck_after_s is not None and not (math.isfinite(stuck_after_s) and stuck_after_s > 0):
            raise ValueError(f"stuck_after_s must be a positive number of seconds or None, got {stuck_after_s!r}")
        self.stuck_after_s = stuck_after_s
        self.teleport_after_s = _time_to_teleport(sim)  # SUMO's --time-to-teleport, None when off
        self.stuck: dict | None = None
        self._progress = (math.nan, -math.inf)  # (time, s) of the last progress
        self._stuck_limit_s: float | None = None  # the longest stuck limit since then
        try:
            self.t_requested = float(sim.simulation.getTime())
            self._check_route()
            self._add(type_id, color, depart_lane, depart_pos, ssm)
        except self._errors as exc:
            raise SimulationError(f"SUMO refused ego {veh_id!r}: {exc}") from None
        self.t_departed = math.nan
        self._t_placed = self.t_requested  # a step() before the first simulation step does nothing

    def _turn_holds(self) -> tuple[tuple[tuple[float, float, str], float, str, float, bool, bool], ...]:
        """(junction crossing, release progress, lane, lane position, a multi-point turn, held
        only if followed) for
        each junction the lane track enters from a road's lane where SUMO is to be shown the ego
        standing on that lane, its front HOLD_BACK_M before the lane's end for a multi-point
        turn, else rolling to a stop HOLD_END_M before it at the latest (`_place`), until its
        body has left the ways of that lane's other links (`_release_s`):
        - each multi-point turn through a junction (safety.turn_crossings). SUMO's drivers see a
          vehicle on lanes only: the ego off them, or on the internal lane of another link, was
          seen by no one, and the cars following it drove on through the junction into the way
          its reverse piece sweeps. It waited at its cusp until they had passed (21-31 s at
          game/square's lit junction A1, where on the next green crossing cars drove into it).
          Held, the followers stop behind it at the line as they would behind a car turning there.
          At a dead end (the lane's links are all the ego's own: the turn's cusp may lie beyond
          the junction, on the road back, safety.turn_crossings) the followers turn round through
          the ego's turn (on fokr_bs_demo five cars in a row drove 0.6 m into it at its cusp),
          but SUMO, shown the ego at the line, sees nothing at the start of the road back either
          and may insert a car there (shown where it is, SUMO keeps the lane it has the ego on
          free): held only where a vehicle comes behind the ego that goes on through the
          junction when the ego enters it (`_coming_behind`), until the turn's end.
        - each junction where SUMO makes no one yield to the ego's link (it has no foes: an
          unregulated junction), held only where a vehicle comes behind it that leaves its lane
          by another link (`_coming_behind`). Such a follower sees the ego only while its back
          is on their lane: on netgenerate's spider centres cars went on straight from behind a
          turning ego (or turned off behind a straight one) at 7-8 m/s into its body, their
          internal lanes beside its way for 10 m and more. Where SUMO arbitrates the ego's link,
          its foes read its approach at the line: there it is not held."""
        track = self.lane_track
        if track is None:
            return ()
        turns = set(self.safety.turn_crossings()) if self.safety.reverse_s else set()
        holds = []
        for crossing in self.safety.junction_crossings():
            i = track.index_at(crossing[0])
            lane = track.lane_ids[i - 1] if i > 0 else ":"
            if lane[0] == ":":
                continue
            turn = crossing in turns
            if not turn and not self._unarbitrated(lane, track.lane_ids[i]):
                continue
            exit_s = self.safety.turn_end_s(crossing) if turn else crossing[1]  # (at a dead end beyond the junction)
            dead_end = turn and all(link[4] in track.lanes for link in self.sim.lane.getLinks(lane))
            if dead_end:  # released at the turn's end, its front on the road back: the followers follow it there
                release = exit_s
            else:
                release = self._release_s(lane, crossing[0], exit_s, soonest=exit_s if turn else crossing[0],
                                          off_lanes=crossing[2] if turn else None)
            if release is not None:
                back = HOLD_BACK_M if turn else HOLD_END_M
                holds.append((crossing, release, lane, max(self.sim.lane.getLength(lane) - back, 0.0), turn, dead_end))
        return tuple(holds)

    def _unarbitrated(self, lane: str, via: str) -> bool:
        """Whether SUMO makes no one yield to the link from `lane` through internal lane `via`:
        it has no foe lanes and no internal foes (every link of an unregulated junction)."""
        lanes = self.sim.lane
        link = next((link for link in lanes.getLinks(lane) if link[4] == via), None)
        return link is not None and not lanes.getFoes(lane, link[0]) and not lanes.getInternalFoes(via)

    def _coming_behind(self, lane: str, other_than: str | None = None) -> bool:
        """Whether a vehicle behind the ego on `lane`, or on the lanes before it within
        HOLD_LOOK_M, has a route that goes on from `lane`'s road (onto another road than
        `other_than`, the road the ego's track takes after the junction, where given)."""
        sim, vehicle = self.sim, self.sim.vehicle
        edge = lane.rsplit("_", 1)[0]
        for before, _offset in self.safety.lanes_before(lane, HOLD_LOOK_M):
            for other in sim.lane.getLastStepVehicleIDs(before):
                if other == self.veh_id:
                    continue
                route = vehicle.getRoute(other)[vehicle.getRouteIndex(other):]
                if edge in route:
                    k = route.index(edge)
                    if k + 1 < len(route) and route[k + 1] != other_than:
                        return True
        return False

    def _release_s(self, lane: str, entry_s: float, exit_s: float, soonest: float,
                   off_lanes: str | None = None) -> float | None:
        """The progress, `soonest` at the soonest (a multi-point turn's exit_s, where the front
        leaves the junction), from which the ego's body keeps HOLD_CLEAR_M from the centre lines
        of the internal lanes of `lane`'s links its lane track does not take (`off_lanes`, a
        junction: nor those of that junction, which a multi-point turn sweeps off its lanes):
        its followers' ways (checked every _HOLD_STEP_M from entry_s up to a body length and
        HOLD_CLEAR_M beyond exit_s). Released as its front left the junction, its back was
        still across them and a follower set off into it. None where the body keeps clear of
        them from entry_s on."""
        sim, mine = self.sim, self.lane_track.lanes
        if off_lanes is not None:  # the ego sweeps junction `off_lanes` off its lanes: its own links' ways are its followers' too
            mine = {name for name in mine if name[0] != ":" or internal_lane_junction(name) != off_lanes}
        todo, seen, points = [link[4] for link in sim.lane.getLinks(lane) if link[4] and link[4] not in mine], set(), []
        while todo:
            inner = todo.pop()
            if inner in seen or inner in mine:
                continue
            seen.add(inner)
            points.append(densified(np.asarray(sim.lane.getShape(inner), float)[:, :2], _HOLD_STEP_M))
            todo += [name for link in sim.lane.getLinks(inner) for name in (link[0], link[4]) if name[:1] == ":"]
        end = float(self.driver.path.length) - self.path_front_offset_m
        s = np.arange(entry_s, min(exit_s + self.body.length_m + HOLD_CLEAR_M, end), _HOLD_STEP_M)
        if not points or not len(s):
            return None
        centres, headings = self._body_along(s)
        near = distance_to_bodies(np.concatenate(points), centres, headings, self.body.length_m,
                                  self.body.width_m) < HOLD_CLEAR_M
        if not near.any():
            return None
        last = int(np.nonzero(near)[0][-1])
        release = float(s[last + 1]) if last + 1 < len(s) else float(s[-1]) + _HOLD_STEP_M
        return max(release, soonest)

    def _hold_at(self, s: float) -> tuple[str, float, bool] | None:
        """Where SUMO is shown the ego, its progress s in a held junction (`_turn_holds`): the
        lane, the position and whether the picture rolls to it (braking at the ego's decel from
        where SUMO has it, see `_place`) rather than stands there; else None. None for good once
        a vehicle comes for the road after the junction (`_coming_after`). A junction no one
        arbitrates is held from where SUMO's picture of the ego, on the lane before it, could no
        longer stop before its end (`_held_lane_pos`; no leap back onto a follower that came up
        behind the ego as it set off), and only where a vehicle behind leaves that lane by
        another link then (`_coming_behind`); a dead end's from the line, only where a vehicle
        behind goes on through it as the ego enters it."""
        for k, ((entry, exit_, _junction), release, lane, pos, turn, if_followed) in enumerate(self._holds):
            if (entry if turn else entry - HOLD_LOOK_IN_M) <= s < release:
                if k in self._released:
                    return None
                track = self.lane_track
                after = track.lane_ids[track.index_at(exit_)]
                if k not in self._engaged and (if_followed or not turn):  # decided once
                    if not turn and not self._held_lane_pos(lane, pos):
                        return None  # not yet, or SUMO has it in the junction already
                    self._engaged.add(k)
                    if not self._coming_behind(lane, None if turn else after.rsplit("_", 1)[0]):
                        self._released.add(k)
                        return None
                if self._coming_after(after, lane):
                    self._released.add(k)
                    return None
                return lane, pos, not turn
        return None

    def _held_lane_pos(self, lane: str, end: float) -> bool:
        """Whether SUMO has the ego on `lane` where, at its speed, braking at its decel it could
        no longer stop before lane position `end`."""
        vehicle = self.sim.vehicle
        if vehicle.getLaneID(self.veh_id) != lane:
            return False
        v = abs(self.v)
        return vehicle.getLanePosition(self.veh_id) + v * self.dt + 0.5 * v * v / self.params.decel_mps2 >= end

    def _coming_after(self, after: str, held_on: str) -> bool:
        """Whether a vehicle on the lanes before lane `after` (the road the held turn ends on;
        within HOLD_LOOK_M, not on `held_on`, where the followers wait behind SUMO's picture),
        whose route goes on along that road, is as near the start of `after` as it brakes from
        its speed at its decel, plus
        HOLD_REACT_S of that speed and HOLD_MARGIN_M. It comes into the ego's body: SUMO shown
        the ego held at the line, it saw nothing there (a car inserted on game/bs3d's road back
        4 s after the ego had set off drove into it); shown where it is, it is its leader."""
        sim, vehicle = self.sim, self.sim.vehicle
        lanes = self.safety.lanes_before(after, HOLD_LOOK_M)
        to_start, edge = self.safety.lane_length(after), after.rsplit("_", 1)[0]
        for lane, offset in lanes:
            if lane == after or lane == held_on:
                continue  # (vehicles on `after` are ahead of the ego or in its body already)
            length = self.safety.lane_length(lane)
            for other in sim.lane.getLastStepVehicleIDs(lane):
                if other == self.veh_id:
                    continue
                v = vehicle.getSpeed(other)
                d = offset - to_start + length - vehicle.getLanePosition(other)
                if d <= v * v / (2.0 * vehicle.getDecel(other)) + v * HOLD_REACT_S + HOLD_MARGIN_M \
                        and edge in vehicle.getRoute(other)[vehicle.getRouteIndex(other):]:
                    return True
        return False

    def _track_at(self, s: float) -> tuple[str, float]:
        """The lane and front lane position the lane track has at progress s."""
        track = self.lane_track
        return track.lane_ids[track.index_at(s)], track.lane_pos(s)

    def _body_along(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The body's centres (N x 2) and headings [rad] at progress s (array) along the path."""
        x, y, theta, _kappa = self.driver.path.evaluate(np.asarray(s, dtype=float))
        to_centre = self.path_front_offset_m - 0.5 * self.body.length_m
        return np.column_stack([x + to_centre * np.cos(theta), y + to_centre * np.sin(theta)]), theta

    @property
    def insertion_delay_s(self) -> float:
        """How long SUMO's insertion check kept the ego waiting (so far, while not departed)."""
        if self.departed:
            return self.t_departed - self.t_requested
        return float(self.sim.simulation.getTime()) - self.t_requested

    def _check_route(self) -> None:
        """SimulationError unless the route fits the driver's path: its edges exist and follow one
        another (a connection from each to the next), and the path starts on the first edge and
        ends on the last (by the lane track when there is one, else by SUMO's map matching of
        the path's ends). moveToXY along a route the path leaves misplaces or loses the ego."""
        sim, edges = self.sim, self.route_edges
        known = set(sim.edge.getIDList())
        missing = [e for e in edges if e not in known]
        if missing:
            raise SimulationError(f"ego {self.veh_id!r} refused: route edge(s) {', '.join(missing)} are not in the network")
        for a, b in zip(edges, edges[1:]):
            if not any(link[0].rsplit("_", 1)[0] == b for i in range(sim.edge.getLaneNumber(a))
                       for link in sim.lane.getLinks(f"{a}_{i}")):
                raise SimulationError(f"ego {self.veh_id!r} refused: its route has no connection from {a} to {b}")
        track = self.lane_track
        if track is not None:
            normal = [e for i, e in enumerate(track.edge_ids) if not e.startswith(":")
                      and (i == 0 or e != track.edge_ids[i - 1])]
            rest = iter(edges)
            if not normal or normal[0] != edges[0] or normal[-1] != edges[-1] or not all(e in rest for e in normal):
                raise SimulationError(f"ego {self.veh_id!r} refused: its route {' '.join(edges)} does not match its path "
                                      f"(the path's lane track runs over {' '.join(normal)})")
            return
        path = getattr(self.driver, "path", None)
        if path is None:
            return
        length = float(path.length)
        for s, expected, where in ((min(1.0, 0.25 * length), edges[0], "start"),
                                   (length - min(5.0, 0.25 * length), edges[-1], "end")):
            x, y, theta, _kappa = (float(a[0]) for a in path.evaluate(np.array([s])))
            xf, yf, _angle = front_bumper_scalar(x, y, theta, self.path_front_offset_m)
            edge = sim.simulation.convertRoad(xf, yf, False, "passenger")[0]
            if edge != expected:
                raise SimulationError(f"ego {self.veh_id!r} refused: its path does not {where} on route edge {expected} "
                                      f"(SUMO maps it onto {edge or 'no edge'}): the route does not match the path")

    def _depart_edge(self, depart_lane: int | None, depart_pos: float | None) -> int:
        """The route index of the edge the ego departs on: the first, or, when the first edge is
        shorter than the front's offset, the one SUMO maps the front bumper at the driver's start
        onto (convertRoad) among those starting within that offset (departing at the first
        edge's end, the first placement leapt the front forward: 3.4 m from a 0.28 m edge of
        game/bs3d, an "implied speed" warning). A front on an internal lane sets `_place_first`:
        the ego is then placed there itself (`_insert_in_place`)."""
        self._place_first = False
        if depart_lane is not None or depart_pos is not None:
            return 0
        first = self.route_edges[0]
        if self.front_offset_m < self.sim.lane.getLength(f"{first}_0"):
            return 0
        xf, yf, _angle = front_bumper_scalar(self.state.x, self.state.y, self.state.theta, self.front_offset_m)
        edge, _pos, _lane = self.sim.simulation.convertRoad(xf, yf, False, "passenger")
        # the edges that start within the front's offset of the route's start
        starts = np.cumsum((0.0,) + self._edge_lengths[:-1])
        reach = self.route_edges[:int(np.searchsorted(starts, self.front_offset_m, side="right"))]
        self._place_first = edge.startswith(":")
        if edge == first or edge.startswith(":") or edge not in reach:
            return 0
        return reach.index(edge)

    def _depart_lane_pos(self, depart_lane: int | None, depart_pos: float | None) -> tuple[int, float]:
        """The departure lane index and front-bumper lane position: given, or where the driver's
        start puts the front bumper on the route edge it departs on (`_depart_edge`)."""
        if depart_lane is not None and depart_pos is not None:
            return int(depart_lane), float(depart_pos)
        track = self.lane_track
        first = self.route_edges[self._sumo_from]
        if track is not None and self._sumo_from == 0 and track.edge_ids[0] == first:
            # the track's lane and position of the front at s = 0 (the end of a first edge
            # shorter than the body when the front is beyond it)
            lane, pos = track.lane_indices[0], track.lane_pos(self.state.s)
        else:
            xf, yf, _angle = front_bumper_scalar(self.state.x, self.state.y, self.state.theta, self.front_offset_m)
            edge, pos, lane = self.sim.simulation.convertRoad(xf, yf, False, "passenger")
            if edge != first:
                lane, pos = 0, 0.0
        lane = int(lane) if depart_lane is None else int(depart_lane)
        length = self.sim.lane.getLength(f"{first}_{lane}")
        pos = float(pos) if depart_pos is None else float(depart_pos)
        return lane, min(max(pos, 0.0), max(length - 0.1, 0.0))

    def _add(self, type_id: str, color, depart_lane: int | None, depart_pos: float | None, ssm: bool = False) -> None:
        sim, body, p = self.sim, self.body, self.params
        if type_id not in sim.vehicletype.getIDList():
            sim.vehicletype.copy("DEFAULT_VEHTYPE", type_id)
            sim.vehicletype.setLength(type_id, body.length_m)
            sim.vehicletype.setWidth(type_id, body.width_m)
            sim.vehicletype.setMinGap(type_id, p.min_gap_m)
            sim.vehicletype.setAccel(type_id, p.accel_mps2)
            sim.vehicletype.setDecel(type_id, p.decel_mps2)
            sim.vehicletype.setEmergencyDecel(type_id, p.emergency_decel_mps2)
            # (the vType's max speed stays the default car's: the set speed is a driving choice, and
            # SUMO measures moveToXY steps along its lanes, which is longer where a path cuts a corner)
            sim.vehicletype.setColor(type_id, color)
            sim.vehicletype.setParameter(type_id, FCD_DEVICE_PARAM, "true")
        if ssm:  # SUMO's SSM device (TTC, DRAC, PET) for the vehicles of this type
            sim.vehicletype.setParameter(type_id, "has.ssm.device", "true")
        route_id = f"{self.veh_id}__route"
        self._junctions = tuple(sim.edge.getToJunction(e) for e in self.route_edges)
        self._edge_lengths = tuple(sim.lane.getLength(f"{e}_0") for e in self.route_edges)
        self._reveal_s = self._turnaround_reveal_s(tuple(sim.edge.getFromJunction(e) for e in self.route_edges))
        self._near_from = self._near_edges()
        vclass = self._vclass = sim.vehicletype.getVehicleClass(type_id)
        self._leap_watch = ([(s0, s1, lanes, False) for s0, s1, lanes in self._turnaround_lanes(vclass)]
                            + [(s0, s1, lanes, True) for s0, s1, lanes in self._junction_leaps(vclass)])
        self._front_xy: tuple[float, float] | None = None  # where SUMO was told the front bumper is
        self.front_xy: tuple[float, float] | None = None  # and where it is
        self.front_angle: float | None = None  # and its heading (SUMO's angle) [deg]
        self._match_cache: dict[int, tuple] = {}  # lane track run -> _match_lanes
        self._match_hint = 0
        self._window_end, self._window_until_s = self._route_window(0, self.state.s)
        self._sumo_from = self._depart_edge(depart_lane, depart_pos)  # the route index of the first edge of the route SUMO holds
        self._window_end = max(self._window_end, self._sumo_from + 1)
        self._window_from = self._sumo_from  # the route index the window was last computed from
        self._routes_set = 0
        track = self.lane_track  # the progress at which the front bumper changes edge (no track: ask every step)
        self._edge_changes = None if track is None else [
            float(track.s_start[k]) for k in range(1, len(track.edge_ids)) if track.edge_ids[k] != track.edge_ids[k - 1]]
        self._route_quiet_until_s = -math.inf  # SUMO's edge of the ego cannot change before this progress
        sim.route.add(route_id, list(self.route_edges[self._sumo_from:self._window_end]))
        lane, pos = self._depart_lane_pos(depart_lane, depart_pos)
        # SUMO refuses for good a departure too fast to stop before the end of the lane (an
        # unprioritised junction right ahead): depart no faster than that allows
        # (SUMO checks with its car-following model's stop speed: Krauss's, with the reaction time tau)
        gap = max(sim.lane.getLength(f"{self.route_edges[self._sumo_from]}_{lane}") - pos - DEPART_STOP_MARGIN_M, 0.0)
        b_tau = p.decel_mps2 * float(sim.vehicletype.getTau(type_id))
        self.v = min(self.v, max(-b_tau + math.sqrt(b_tau * b_tau + 2.0 * p.decel_mps2 * gap), 0.0))
        self._pending_add = dict(typeID=type_id, depart="now", departLane=str(lane), departPos=repr(pos),
                                 departSpeed=repr(float(self.v)))
        if not self._place_first:
            self._add_now(route_id)
        else:  # SUMO cannot insert on an internal lane: added once the place is free, then placed there
            self._pending_route = route_id
            self._insert_in_place()

    def _add_now(self, route_id: str) -> None:
        self.sim.vehicle.add(self.veh_id, route_id, **self._pending_add)
        self.sim.vehicle.setSpeedMode(self.veh_id, 0)
        self._pending_route = None

    def _insert_in_place(self) -> bool:
        """Where the front bumper at the driver's start is on an internal lane beyond a first
        edge shorter than the front's offset (SUMO inserts on normal lanes only, at that edge's
        end: the first placement then leapt the front 3.4 m, an "implied speed" warning, from a
        0.28 m edge of game/bs3d): once no vehicle keeps the ego out of its place
        (contact.place_blocker: SUMO's insertion gaps), add it and move it there (moveToXY
        inserts it in the next step). False while a vehicle keeps it out (`_blocker`)."""
        xf, yf, angle = front_bumper_scalar(self.state.x, self.state.y, self.state.theta, self.front_offset_m)
        p = self.params
        self._blocker = place_blocker(self.sim, body_corners(xf, yf, angle, self.body.length_m, self.body.width_m),
                                      self.v, p.decel_mps2, p.min_gap_m)
        if self._blocker is not None:
            return False
        self._add_now(self._pending_route)
        self.sim.vehicle.moveToXY(self.veh_id, "", -1, xf, yf, angle, KEEP_ROUTE)
        self.sim.vehicle.setSpeed(self.veh_id, float(self.v))
        return True

    def _turnaround_reveal_s(self, from_junctions: tuple[str, ...]) -> dict[int, float]:
        """{m: s} for each route edge m followed by its own reverse (a turnaround: by their
        junctions, or by SUMO's connection, `_turns_round`): SUMO is given
        the reverse edge from progress s on, TURNAROUND_REVEAL_M before the front bumper leaves
        edge m (by the lane track; nothing without one; an edge the track never has the front on is
        passed over, not the end of the search). Its lanes lie beside edge m's all along,
        and SUMO's map matching, which scans the route ahead for the nearest lane, had put the ego
        onto it at edge m's start for a step (a 179 m jump on game/A10KW)."""
        track, edges, out = self.lane_track, self.route_edges, {}
        if track is None:
            return out
        k, runs = 0, track.edge_ids
        for m in range(len(edges) - 1):
            j = k
            while j < len(runs) and runs[j] != edges[m]:
                j += 1
            if j == len(runs):  # an edge too short for the front to be on it at any sample
                continue
            k = j
            while k + 1 < len(runs) and runs[k + 1] == edges[m]:
                k += 1
            if k + 1 >= len(runs):
                break
            if (from_junctions[m + 1] == self._junctions[m] and self._junctions[m + 1] == from_junctions[m]) \
                    or self._turns_round(edges[m], edges[m + 1]):
                out[m] = float(track.s_start[k + 1]) - TURNAROUND_REVEAL_M
        return out

    def _turns_round(self, edge_in: str, edge_out: str) -> bool:
        """Whether SUMO's connection from edge_in to edge_out is a turnaround (direction "t"):
        also where the two are not each other's reverse by their junctions (sumolib's
        scenarios/net.net.xml splits its roads with geometry nodes, so the road back from a dead
        end ends at another node than the road in starts at; there the three-point turn's front
        crossed between the U's arms unwatched, an "implied speed" leap of 6.3 m)."""
        lanes = self.sim.lane
        return any(link[0].rsplit("_", 1)[0] == edge_out and link[6] == "t"
                   for i in range(self.sim.edge.getLaneNumber(edge_in)) for link in lanes.getLinks(f"{edge_in}_{i}"))

    def _turnaround_lanes(self, vclass: str) -> list[tuple[float, float, dict]]:
        """(s0, s1, lanes) for each turnaround of `_turnaround_reveal_s`: from progress s0 (where
        SUMO is given the reverse edge) to s1 (TURNAROUND_AFTER_M past the front's last entry to
        the reverse edge there, by the lane track, and past the last cusp of a multi-point turn
        there: SUMO may match the front back onto the road before at a cusp) SUMO's lanes of the turnaround, {lane id:
        (offset [m] of its start along the route from the incoming edge's start, length [m],
        shape, half width [m], internal)}: the incoming edge's lanes, the internal lanes of its
        connections to the reverse edge and the reverse edge's lanes that allow `vclass` (SUMO's
        map matching skips the others: a sidewalk) (see `_relocate_leap`)."""
        track, edges, out = self.lane_track, self.route_edges, []
        for m, s0 in sorted(self._reveal_s.items()):
            edge_in, edge_out = edges[m], edges[m + 1]
            lanes = self._connection_lanes(edge_in, edge_out, vclass)
            k = next((k for k, e in enumerate(track.edge_ids) if e == edge_out and track.s_start[k] >= s0), None)
            if k is None:
                continue
            j = k  # the front's last entry to edge_out among the runs on the turnaround's lanes
            while j + 1 < len(track.lane_ids) and track.lane_ids[j + 1] in lanes:
                j += 1
                if track.edge_ids[j] == edge_out and track.edge_ids[j - 1] != edge_out:
                    k = j
            s1 = float(track.s_start[k]) + TURNAROUND_AFTER_M
            for r0, r1, *_rest in self.reverse_watch.spans:  # and past the turn's last cusp
                if s0 <= r0 <= s1:
                    s1 = max(s1, r1 + TURNAROUND_AFTER_M)
            out.append((s0, s1, lanes))
        return out

    def _connection_lanes(self, edge_in: str, edge_out: str, vclass: str) -> dict:
        """The lanes of the junction from route edge edge_in to edge_out that SUMO may match the
        front onto, {lane id: (offset [m] of its start along the route from edge_in's start,
        length [m], shape, half width [m], internal)}: edge_in's lanes, the internal lanes of its
        connections to edge_out (both parts of a left turn's with a waiting point) and edge_out's
        lanes, those that allow `vclass` (SUMO's map matching skips the others: a sidewalk)."""
        sim = self.sim
        length_in = sim.lane.getLength(f"{edge_in}_0")
        offsets = {f"{edge_in}_{i}": 0.0 for i in range(sim.edge.getLaneNumber(edge_in))}
        length_via = 0.0
        for i in range(sim.edge.getLaneNumber(edge_in)):
            for link in sim.lane.getLinks(f"{edge_in}_{i}"):
                via, along = link[4], length_in
                if not via or link[0].rsplit("_", 1)[0] != edge_out:
                    continue
                while via and via not in offsets:  # the internal lanes of the connection, in turn
                    offsets[via] = along
                    along += sim.lane.getLength(via)
                    nxt = sim.lane.getLinks(via)
                    via = nxt[0][4] if nxt else ""
                length_via = max(length_via, along - length_in)
        offsets.update((f"{edge_out}_{i}", length_in + length_via) for i in range(sim.edge.getLaneNumber(edge_out)))
        lanes = {}
        for lane, offset in offsets.items():
            shape = np.asarray(sim.lane.getShape(lane), float)[:, :2]
            if len(shape) >= 2 and vclass in sim.lane.getAllowed(lane):
                lanes[lane] = (offset, sim.lane.getLength(lane), shape, 0.5 * sim.lane.getWidth(lane), lane.startswith(":"))
        return lanes

    def _junction_leaps(self, vclass: str) -> list[tuple[float, float, dict]]:
        """(s0, s1, lanes) as `_turnaround_lanes` gives them, around each junction where the lane
        track's lane positions of the front leap: from one sample to the next, SUMO's distance
        along the lanes exceeds the path's by more than LEAP_SLACK_M (an internal lane that runs
        away from the path: game/DRT's junction 1685653005, whose straight connection goes 4.7 m
        sideways to a road that starts behind the incoming one's end; SUMO's lane position
        crept back while the ego drove on, then leapt 8.4 m, an "implied speed" warning), watched
        from JUNCTION_LEAP_WATCH_M before the leap to as far past it (see `_relocate_leap`)."""
        track, out = self.lane_track, []
        if track is None:
            return out
        ss, pos = track.sample_s, track.sample_lane_pos
        runs = np.searchsorted(track.s_start, ss, side="right") - 1
        run_a, run_b = runs[:-1], runs[1:]
        edge_of = np.asarray(track.edge_ids, dtype=object)
        length_of = np.array([self.sim.lane.getLength(lane) for lane in track.lane_ids])
        # SUMO's distance along the lanes between neighbouring samples: on one lane or across a
        # lane change the positions' difference, into the next run the rest of the lane and on
        along = np.where((run_a == run_b) | (edge_of[run_a] == edge_of[run_b]), pos[1:] - pos[:-1],
                         np.where(run_b == run_a + 1, length_of[run_a] - pos[:-1] + pos[1:], -np.inf))
        edges, last = list(self.route_edges), None
        for j in np.flatnonzero(along - np.diff(ss) > LEAP_SLACK_M):
            a, b = int(runs[j]), int(runs[j + 1])
            k_in = next((k for k in range(a, -1, -1) if track.edge_ids[k] in edges), None)
            k_out = next((k for k in range(b, len(track.edge_ids)) if track.edge_ids[k] in edges and k != k_in), None)
            if k_in is None or k_out is None:
                continue
            edge_in, edge_out = track.edge_ids[k_in], track.edge_ids[k_out]
            i = edges.index(edge_in)
            if i + 1 >= len(edges) or edges[i + 1] != edge_out:
                continue
            s0, s1 = float(ss[j]) - JUNCTION_LEAP_WATCH_M, float(ss[j + 1]) + JUNCTION_LEAP_WATCH_M
            if out and last == (edge_in, edge_out) and out[-1][1] >= s0:
                out[-1] = (out[-1][0], s1, out[-1][2])  # the same junction: one window
                continue
            out.append((s0, s1, self._connection_lanes(edge_in, edge_out, vclass)))
            last = (edge_in, edge_out)
        return out

    def _relocate_leap(self, xf: float, yf: float, s: float) -> None:
        """Around a turnaround (and a junction of `_junction_leaps`), place the ego at once (moveTo)
        where SUMO's map matching will put the front bumper (xf, yf) when that is further along the
        route than the front moved.
        SUMO's turnaround lane is a U round the lanes' ends, and its lane position of a point is
        that of the nearest point of the lane's shape (the nearest lane of the route, within half
        a lane width counting as 0, the lower numerical id, internal lanes first, on a tie): where
        a multi-point turn's front crosses between the U's arms, or from the incoming lane to the
        outgoing one, that position leaps by up to the length of the U while the front moves a
        few centimetres, and moveToXY took the leap for a move (3.3 m in a 0.05 s step, an
        "implied speed" warning, on game/DRT's dead end). Placed there first, the ego's moveToXY
        is the few centimetres the front moved. The ego is placed as ever otherwise (a leap
        backwards SUMO takes for a relocation anyway).
        Around a junction of `_junction_leaps` SUMO's choice between the internal lane and the
        road after it is not that rule's (on game/DRT's junction 1685653005 it took the road 2.1
        m off over the internal lane 0.6 m off), so there the front is placed first on the lane
        furthest along the route of those it is within JUNCTION_LEAP_NEAR_M of beyond half their
        width: where SUMO matches it onto a lane before that, it is a leap backwards."""
        found = next(((w, ahead) for s0, s1, w, ahead in self._leap_watch if s0 <= s <= s1), None)
        if found is None or self._front_xy is None:
            return
        watch, ahead = found
        vehicle = self.sim.vehicle
        lane = vehicle.getLaneID(self.veh_id)
        if lane not in watch:
            return
        now = watch[lane][0] + float(vehicle.getLanePosition(self.veh_id))
        best = None
        for cand, (offset, length, shape, half_width, internal) in watch.items():
            dist, along = project_to_polyline(np.array([[xf, yf]]), shape)
            total = float(np.hypot(*np.diff(shape, axis=0).T).sum())
            pos = float(along[0]) * (length / total if total > 0 else 0.0)
            off = max(float(dist[0]) - half_width, 0.0)
            if ahead:  # the furthest along the route of the lanes the front is near
                if off > JUNCTION_LEAP_NEAR_M:
                    continue
                key = (-(offset + pos), cand)
            else:
                key = (off, not internal, cand)
            if best is None or key < best[0]:
                best = (key, cand, pos, offset)
        if best is None:
            return
        _key, cand, pos, offset = best
        moved = math.hypot(xf - self._front_xy[0], yf - self._front_xy[1])
        if offset + pos - now > moved + LEAP_SLACK_M:
            try:
                vehicle.moveTo(self.veh_id, cand, pos)
            except self._errors:  # not on the route SUMO holds: moveToXY as ever
                pass

    def _route_window(self, i: int, s: float) -> tuple[int, float]:
        """The end (exclusive index) of the route SUMO holds while the ego is on route edge i at
        progress s, and the progress from which it may grow without a change of edge: up to and
        with the edge that enters a junction passed once already from edge i on, and up to an
        edge followed by its own reverse until the ego is near the turnaround
        (`_turnaround_reveal_s`). SUMO's map matching scans the whole route ahead for the nearest
        lane, and on a route through a junction twice it matched the ego onto the second pass (a
        302 m jump on game/grid6). Nor does it hold an edge whose lanes come as near the lanes of
        an edge from i on, but the one just before it, as their half widths and
        ROUTE_NEAR_MARGIN_M (`_near_edges`; the window only grows, so until the ego has passed
        them all): where the route passes under itself (game/highway's loop ramp under the road
        it joins 440 m on) SUMO matched the ego onto the later edge, a 442 m leap, and the car
        behind it drove into it."""
        seen: set[str] = set()
        for m in range(i, len(self._junctions)):
            if any(k >= i for k in self._near_from[m]):
                return m, math.inf
            if self._junctions[m] in seen:
                return m + 1, math.inf
            seen.add(self._junctions[m])
            reveal = self._reveal_s.get(m)
            if reveal is not None and s < reveal:
                return m + 1, reveal
        return len(self.route_edges), math.inf

    def _near_edges(self) -> tuple[frozenset[int], ...]:
        """For each route index m, the indices k <= m - 2 of the other edges whose lanes come
        within both half widths and ROUTE_NEAR_MARGIN_M of edge m's (the edge just before m
        meets it at their junction and does not count): until the ego is past edge k, SUMO does
        not hold edge m (`_route_window`). One look at every lane shape of the
        route, bounding boxes first."""
        lanes, edge = self.sim.lane, self.sim.edge
        shapes, widths = [], []
        for e in self.route_edges:
            names = [f"{e}_{k}" for k in range(edge.getLaneNumber(e))]
            shapes.append([densified(np.asarray(lanes.getShape(n), float)[:, :2], 1.0) for n in names])
            widths.append(max((lanes.getWidth(n) for n in names), default=0.0))
        boxes = np.array([np.concatenate([np.vstack(sh).min(axis=0), np.vstack(sh).max(axis=0)])
                          if sh else [np.inf, np.inf, -np.inf, -np.inf] for sh in shapes])
        out = []
        for m, sh in enumerate(shapes):
            near = set()
            for k in range(m - 1):
                if self.route_edges[k] == self.route_edges[m]:
                    continue  # (the same edge again: its junction is passed twice, `_route_window`)
                reach = 0.5 * (widths[k] + widths[m]) + ROUTE_NEAR_MARGIN_M
                if boxes[k, 0] - reach > boxes[m, 2] or boxes[m, 0] - reach > boxes[k, 2] \
                        or boxes[k, 1] - reach > boxes[m, 3] or boxes[m, 1] - reach > boxes[k, 3]:
                    continue
                if any(float(project_to_polyline(a, b)[0].min()) < reach for a in sh for b in shapes[k] if len(b) >= 2):
                    near.add(k)
            out.append(frozenset(near))
        return tuple(out)

    def _behind_from(self, i: int) -> int:
        """The first route index SUMO's route keeps while the ego is on route edge i: the edges
        passed back to ROUTE_BEHIND_M behind the start of edge i (at least one)."""
        start, behind = i, 0.0
        while start > 0 and (start == i or behind < ROUTE_BEHIND_M):
            start -= 1
            behind += self._edge_lengths[start]
        return start

    def _route_quiet_s(self, s: float) -> float:
        """The progress up to which, from s on, the front bumper stays more than ROUTE_CHECK_M
        from any change of edge along the lane track (s itself when it is that near one; -inf
        without a track: SUMO is asked every step)."""
        changes = self._edge_changes
        if changes is None:
            return -math.inf
        k = bisect.bisect_right(changes, s - ROUTE_CHECK_M)
        if k == len(changes):
            return math.inf
        return max(changes[k] - ROUTE_CHECK_M, s)

    def _update_route(self) -> None:
        """On a change of edge, the route SUMO holds: from ROUTE_BEHIND_M behind the ego's edge
        (`_behind_from`) to the end of the window (`_route_window`; more of it once the ego has
        passed the first visit of a junction it goes through again, or comes near a turnaround).
        SUMO keeps the edges passed on setRoute and its map matching scans them backwards, where
        a passed lane as near as the ego's own wins (anywhere on its surface, on a tie the lower
        numerical id): crossing a junction the second time it put the ego onto the first pass's
        internal lane there (a 302 m jump on game/grid6). A route set by id drops them.

        SUMO's route index is asked only within ROUTE_CHECK_M of a change of edge along the lane
        track (`_route_quiet_s`): elsewhere SUMO's edge of the ego is the one it had."""
        s = self.state.s
        if s < self._route_quiet_until_s and s < self._window_until_s:
            return
        self._route_quiet_until_s = self._route_quiet_s(s)
        j = self.sim.vehicle.getRouteIndex(self.veh_id)
        i = self._sumo_from + j
        if i == self._window_from and self.state.s < self._window_until_s:
            return
        self._window_from = i
        end, self._window_until_s = self._route_window(max(i, 0), self.state.s)
        end = max(end, self._window_end)
        start = max(self._behind_from(i), self._sumo_from) if j >= 0 else self._sumo_from
        if end > self._window_end or start > self._sumo_from:
            self._routes_set += 1
            route_id = f"{self.veh_id}__route{self._routes_set}"
            self.sim.route.add(route_id, list(self.route_edges[start:end]))
            try:
                self.sim.vehicle.setRouteID(self.veh_id, route_id)
            except self._errors:  # refused while SUMO has the ego on a lane leading elsewhere (mid-turnaround)
                self._window_until_s = min(self._window_until_s, self.state.s + ROUTE_RETRY_M)
                return
            self.safety.route_changed()
            self._sumo_from, self._window_end = start, end

    def _place(self, state: EgoState, t: float) -> None:
        xf, yf, angle = front_bumper_scalar(state.x, state.y, state.theta, self.front_offset_m)
        vehicle = self.sim.vehicle
        self.front_xy, self.front_angle = (xf, yf), angle
        hold = self._hold_at(state.s) if self._holds and self.departed else None
        if hold is not None:  # in a held junction: SUMO sees it wait at the line (`_turn_holds`)
            lane, pos, rolling = hold
            # (coming to a standstill at its decel: SUMO takes a sudden stop for emergency braking)
            self._held_v = max(self._held_v - self.params.decel_mps2 * self.dt, 0.0) if self._held else abs(self.v)
            if rolling:  # on from where SUMO has it, as far as that speed takes it
                pos = min((self._held_pos if self._held else vehicle.getLanePosition(self.veh_id))
                          + self._held_v * self.dt, pos)
            self._held_pos = pos
            vehicle.moveTo(self.veh_id, lane, pos)
            vehicle.setSpeed(self.veh_id, self._held_v)
            self._held = True
            self._front_xy = None
            v = getattr(self.driver, "speed_mps", self.v)
        else:
            if self._held:  # out of the junction: first onto the lane it is on, then moveToXY moves it centimetres
                self._held = False
                try:
                    vehicle.moveTo(self.veh_id, *self._track_at(state.s))
                except self._errors:
                    pass
            if self.departed:  # before the move: SUMO maps it along the route it holds then
                self._update_route()
                xf, yf = self._matched_front(xf, yf, state.s)
                if self._leap_watch:
                    self._relocate_leap(xf, yf, state.s)
            vehicle.moveToXY(self.veh_id, "", -1, xf, yf, angle, KEEP_ROUTE)
            self._front_xy = (xf, yf)
            # the driver's own speed where it has one: signed on reverse pieces, 0 at a cusp (SUMO is
            # told its magnitude: it has no reverse gear)
            v = getattr(self.driver, "speed_mps", self.v) if self.departed and state.s > 0.0 else self.v
            vehicle.setSpeed(self.veh_id, abs(v))
        s = state
        self._log.append((t, s.x, s.y, s.theta, s.s, v, s.phi))
        self._t_placed = t

    def _matched_front(self, xf: float, yf: float, s: float) -> tuple[float, float]:
        """Where SUMO is told the front bumper (xf, yf) is, at progress s, so that it keeps the
        ego on the internal lane it is on (the lane track's). SUMO takes the nearest lane of the
        route's edges and of the internal edges between them, any of their lanes: where another
        lane of the junction's internal edges is as near (fokr_bs's junction 38: a right turn's
        front swung out 1.85 m from its lane, 1.75 m from the turn from the lane beside), SUMO
        had the ego there, where its follower did not see it, then leapt 19.8 m back onto its
        lane ("implied speed"). And it takes a vehicle whose offset from its lane is half their
        widths or more off the road (a spider junction's left turn: the front 2.5-2.8 m out from
        the first part of its internal lane; off the road for 4.6 s, its follower drove into
        it). There the point is moved towards the ego's lane, to the offset within
        MATCH_ROAD_MARGIN_M of that limit or, where that is not enough, by the first of
        MATCH_SHARES of its offset that makes it nearer to that lane than to any other by
        MATCH_MARGIN_M, and within half that lane's width while the other is not within half its
        own (a rule of SUMO's matching in some versions); by MATCH_MAX_M at most (moved 2.6 m,
        SUMO's picture of the ego was in its follower's way, and SUMO saw a collision where the
        bodies kept apart); unchanged where none does. The body checks (`front_xy`) keep the
        real front."""
        lanes = self._match_lanes(s)
        if lanes is None:
            return xf, yf
        own, half, others = lanes
        limit = half + 0.5 * self.body.width_m - MATCH_ROAD_MARGIN_M  # (SUMO's, less the margin)
        point = np.array([xf, yf])
        d_own, foot = nearest_point(own, point)
        if d_own <= limit and self._matches(point, d_own, half, others):
            return xf, yf
        for share in ((limit / d_own if d_own > limit else 1.0),) + MATCH_SHARES:
            q = foot + share * (point - foot)
            if (1.0 - share) * d_own > MATCH_MAX_M:
                break  # (SUMO's picture of the ego would be too far from it: its collision check and its drivers use it)
            if share * d_own <= limit and self._matches(q, share * d_own, half, others):
                return float(q[0]), float(q[1])
        return xf, yf

    @staticmethod
    def _matches(point: np.ndarray, d_own: float, half: float, others) -> bool:
        off_own = max(d_own - half, 0.0)
        for shape, other_half in others:
            d, _foot = nearest_point(shape, point)
            if d <= d_own + MATCH_MARGIN_M or max(d - other_half, 0.0) <= off_own + (MATCH_MARGIN_M if off_own > 0.0 else 0.0):
                return False
        return True

    def _match_lanes(self, s: float):
        """(the shape of the internal lane the lane track has the front on at progress s, its
        half width, ((shape, half width) of each other lane of the internal edges the track
        crosses that junction by)), or None off a junction's internal lanes. Worked out once per
        run of the lane track."""
        track = self.lane_track
        if track is None:
            return None
        i = self._match_hint = track.index_at(s, self._match_hint)
        lane = track.lane_ids[i]
        if lane[0] != ":":
            return None
        found = self._match_cache.get(i)
        if found is None:
            junction = internal_lane_junction(lane)
            k0 = k1 = i
            while k0 > 0 and track.lane_ids[k0 - 1][0] == ":" and internal_lane_junction(track.lane_ids[k0 - 1]) == junction:
                k0 -= 1
            while k1 + 1 < len(track.lane_ids) and track.lane_ids[k1 + 1][0] == ":" \
                    and internal_lane_junction(track.lane_ids[k1 + 1]) == junction:
                k1 += 1
            mine, others = set(track.lane_ids[k0:k1 + 1]), ()
            if k0 > 0 and k1 + 1 < len(track.lane_ids):
                lanes = self._connection_lanes(track.edge_ids[k0 - 1], track.edge_ids[k1 + 1], self._vclass)
                others = tuple((shape, half) for name, (_o, _l, shape, half, internal) in lanes.items()
                               if internal and name not in mine)
            shape = np.asarray(self.sim.lane.getShape(lane), float)[:, :2]
            found = self._match_cache[i] = (shape, 0.5 * self.sim.lane.getWidth(lane), others) if len(shape) >= 2 else ()
        return found or None

    def _look_behind(self) -> None:
        """Before a reverse piece stop short of its cusp, and on one stop, while a vehicle is
        within reach of the area the body still sweeps (sim.reversing): reason "reverse"."""
        s = self.state.s
        span = self.reverse_watch.span_at(s)
        if span is None:
            return
        blocker = self.reverse_watch.blocker(s, span)
        if blocker is None:
            return
        s0 = span[0]
        p = self.params
        if s < s0:  # still forward: stop before the cusp
            v = math.sqrt(2.0 * p.decel_mps2 * max(s0 - s - REVERSE_STOP_BEFORE_M, 0.0))
            v = max(v, self.v - p.emergency_decel_mps2 * self.dt)
        else:
            v = max(self.v - p.emergency_decel_mps2 * self.dt, 0.0)
        if v < self.v:
            self.v = v
            self.safety.reason, self.safety.foe = "reverse", blocker

    def _count_stop(self, reason: str, foe: str, dt: float) -> None:
        self.stopped_s[reason] = self.stopped_s.get(reason, 0.0) + dt
        if foe:
            self.stop_foes.setdefault(reason, set()).add(foe)

    def _is_stuck(self, t: float) -> bool:
        """No progress (PROGRESS_M) for the stuck limit, or SUMO about to teleport the ego: record
        why in `stuck`."""
        if self.state.s > self._progress[1] + PROGRESS_M:
            self._progress = (t, self.state.s)
            self._stuck_limit_s = None
        reason, foe = self.safety.reason, self.safety.foe
        limit = self._stuck_limit(reason)
        if limit is not None:  # the longest limit of the reasons held for since the last progress
            limit = self._stuck_limit_s = max(limit, self._stuck_limit_s or 0.0)
        if reason == "cruise":  # nothing holds the ego (its leader has just gone): it moves on
            limit = None
        waited, teleport = t - self._progress[0], self.teleport_after_s
        if teleport is not None and self.v < 2.0 * SUMO_HALTING_MPS:  # SUMO may count it as waiting
            sumo_waiting = float(self.sim.vehicle.getWaitingTime(self.veh_id))
            if sumo_waiting >= teleport - TELEPORT_GUARD_S:
                limit, waited = teleport - TELEPORT_GUARD_S, max(waited, sumo_waiting)
        if limit is None or waited < limit:
            return False
        vehicle = self.sim.vehicle
        if foe and foe in vehicle.getIDList() and vehicle.getSpeed(foe) < STANDING_MPS:
            reason = "deadlock"
        self.stuck = {"reason": reason, "foe": foe, "t_s": t, "s_m": self.state.s, "since_s": waited,
                      "limit_s": limit}
        return True

    def _stuck_limit(self, reason: str) -> float | None:
        """How long [s] the ego may make no progress for `reason` before it counts as stuck."""
        limit = self.stuck_after_s
        if limit is None:
            return None
        if reason == "light":
            limit *= STUCK_AT_LIGHT_FACTOR
        elif reason == "leader" and self.teleport_after_s is not None:
            limit = max(limit, self.teleport_after_s)  # SUMO teleports a gridlock's head by then
        return limit

    def step(self) -> bool:
        """Advance the ego by one simulation period; False once it has arrived and left. A second
        call within the same simulation step does nothing."""
        if self.arrived:
            return False
        t = self._t_placed
        try:
            t = self.sim.simulation.getTime()
            if t == self._t_placed:
                return True
            done = self.prepare_step(t)
            if done is not None:
                return done
            self.state = self.driver.step(self.state, self.v, self.dt)
            self._place(self.state, t)
        except self._errors as exc:
            return self.handle_error(exc, t)
        return True

    def prepare_step(self, t: float) -> bool | None:
        """The part of `step` at SUMO time t before the driver moves: departure, arrival, the
        safe speed `v` and stuck detection. Returns step()'s result when the ego does not drive
        this step, None when the driver is to step from `state` at `v` and the ego be placed
        (`_place(state, t)`). EgoFleet calls it for all its egos, then steps their drivers at once."""
        if not self.departed:
            if self._pending_route is not None:
                if not self._insert_in_place():
                    self._count_stop("insertion", self._blocker, self.dt)
                return True
            if self.veh_id not in self.sim.simulation.getDepartedIDList():
                self._count_stop("insertion", "", self.dt)  # SUMO's insertion check has not found the gap yet
                return True
            self.departed = True
            self.t_departed = t
            self._progress = (t, self.state.s)
            self._place(self.state, t)
            return True
        if self.state.s >= self._s_arrive:  # the front bumper at the end of the route, as SUMO's arrival
            self.sim.vehicle.remove(self.veh_id, tc.REMOVE_ARRIVED)
            self.arrived = True
            return False
        self.safety.held_at = self._track_at(self.state.s) if self._held else None
        self.v = self.safety.speed(self.v, self.dt, self.state.s, self._lane_changes)
        self.body_contacts.check(t, *self.safety.at, front_xy=self.front_xy, angle_deg=self.front_angle,
                                 anywhere=self._held)
        if self.reverse_watch.spans:
            self._look_behind()
        if self.v < STANDING_MPS:
            self._count_stop(self.safety.reason, self.safety.foe, self.dt)
        if self._is_stuck(t):
            self.sim.vehicle.remove(self.veh_id)
            return False
        return None

    def handle_error(self, exc: Exception, t: float) -> bool:
        """A SUMO error while stepping: False when the ego has arrived meanwhile (SUMO removed it),
        else SimulationError naming the time (or the lost connection)."""
        try:
            if self.veh_id in self.sim.simulation.getArrivedIDList():
                self.arrived = True
                return False
            t = self.sim.simulation.getTime()
        except self._errors:  # the connection itself is gone (e.g. the sumo-gui window closed)
            raise SimulationError(f"SUMO connection lost at t={t:.2f} s driving ego {self.veh_id!r}: "
                                  f"{exc}") from None
        raise SimulationError(f"SUMO error at t={t:.2f} s driving ego {self.veh_id!r}: {exc}") from None

    def trajectory(self) -> dict[str, np.ndarray]:
        """The placed states: t (SUMO time at which fcd-output reports the pose), guiding point x,
        y, theta, progress s, speed v (negative on reverse pieces), steering phi; one row per
        placement."""
        rows = np.array(self._log, dtype=float).reshape(-1, len(TRAJECTORY_FIELDS))
        return {name: rows[:, i] for i, name in enumerate(TRAJECTORY_FIELDS)}


def _time_to_teleport(sim) -> float | None:
    """SUMO's --time-to-teleport of the running simulation [s], None when teleporting is off."""
    value = float(sim.simulation.getOption("time-to-teleport"))
    return value if value > 0 else None

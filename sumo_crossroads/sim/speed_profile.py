"""The ego's target speed along its planned path: a `SpeedProfile`, planned once before driving.

At every sample of the path the speed is capped by the curvature (lateral acceleration
v^2 |kappa| <= a_lat, and v times the body's yaw rate <= a_lat: under the paper's model the body
turns less or more than the path where the steering changes), by the sharpness (the steering rate |dphi/ds| v the vehicle model needs
to follow the path's change of curvature <= the steering rate limit), by SUMO's speed limit of
the lane the ego is on there (a sim.lanes_along.LaneTrack) and by the set speed; then a
backward pass lowers it so that the ego can brake into each cap at `decel` and a forward pass so
that it can reach each speed from the one before at `accel` (both over the samples, vectorised).
The safety layer (sim.safety) caps its speed with the profile each step and still lowers it for
traffic."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from ..control import ActuatorParams, VehicleParams, vehicle_model

SAMPLE_DS_M = 0.25
MAX_SPEED_MPS = 70.0  # a set speed above this is refused (252 km/h)
DEFAULT_LATERAL_ACCEL_MPS2 = 2.0
MIN_PROFILE_MPS = 0.5  # no cap goes below this (a path standing still would never arrive)
# The ego's profile brakes a little below its decel (SUMO's vType decel): braking planned at exactly
# that decel exceeds it by rounding over a step, and SUMO warns of an emergency braking.
PROFILE_DECEL_SHARE = 0.9


def check_set_speed(v) -> float:
    """v as a float when it is a speed the ego can be set to (0 < v <= MAX_SPEED_MPS m/s), else
    ValueError."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 0 < v <= MAX_SPEED_MPS):
        raise ValueError(f"speed must be a number of m/s in (0, {MAX_SPEED_MPS:g}], got {v!r}")
    return float(v)


@dataclass(frozen=True)
class SpeedProfile:
    """Target speed `v` [m/s] at the progress samples `s` [m] (ascending) of a path, and what
    limited each sample (`reason`: set, curvature, sharpness, lane, brake, accel)."""

    s: np.ndarray
    v: np.ndarray
    reason: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # the per-step lookup (`cap`) on Python floats: a list of the speeds and, on a uniform
        # grid (the last interval may be shorter), its spacing
        d = np.diff(self.s)
        uniform = d.size > 0 and d[0] > 0 and np.allclose(d[:-1], d[0], rtol=1e-9, atol=1e-12) and d[-1] <= d[0] * (1 + 1e-9)
        object.__setattr__(self, "_speeds", [float(x) for x in self.v])
        object.__setattr__(self, "_grid", [float(x) for x in self.s])
        object.__setattr__(self, "_ds", float(d[0]) if uniform else None)
        object.__setattr__(self, "_s0", float(self.s[0]) if self.s.size else 0.0)
        # the time to each sample from the first, the profile linear in speed between samples
        mean = 0.5 * (self.v[1:] + self.v[:-1])
        object.__setattr__(self, "_t", np.r_[0.0, np.cumsum(np.diff(self.s) / np.maximum(mean, 1e-9))])

    def at(self, s: float) -> float:
        """The target speed at progress s (linear between samples)."""
        return float(np.interp(s, self.s, self.v))

    def cap(self, s: float, reach: float) -> float:
        """The least target speed over [s, s + reach]: the speed the ego may keep while it covers
        the next `reach` metres (the profile linear between its samples, as `at`). The samples
        bracketing the stretch were taken whole before: at low speeds, where the profile brakes
        steeply, each new sample lowered the cap by as much as a 0.25 m step of the profile in
        one simulation step (7.5 m/s^2 stair steps, SUMO's emergency braking warnings)."""
        speeds = self._speeds
        end = s + max(reach, 0.0)
        lo, hi = self._after(s), self._after(end)  # the samples strictly inside (s, end]
        least = min(self._at(s, lo), self._at(end, hi))
        return min(least, min(speeds[lo:hi])) if hi > lo else least

    def _after(self, s: float) -> int:
        """The index of the first sample beyond s (len on or beyond the last)."""
        grid, ds = self._grid, self._ds
        if ds is not None:
            i = min(max(int((s - self._s0) // ds) + 1, 0), len(grid))
            while i < len(grid) and grid[i] <= s:  # the last interval may be shorter; rounding
                i += 1
            while i > 0 and grid[i - 1] > s:
                i -= 1
            return i
        return bisect.bisect_right(grid, s)

    def _at(self, s: float, after: int) -> float:
        """The profile at s on floats, `after` = _after(s)."""
        grid, speeds = self._grid, self._speeds
        if after == 0:
            return speeds[0]
        if after == len(grid):
            return speeds[-1]
        a, b = grid[after - 1], grid[after]
        return speeds[after - 1] + (speeds[after] - speeds[after - 1]) * ((s - a) / (b - a))

    @property
    def driving_time_s(self) -> float:
        """The time the profile takes from start to end."""
        return float(self._t[-1]) if self.s.size > 1 else 0.0

    def time_s(self, s0: float, s1: float) -> float:
        """The time the profile takes from progress s0 to s1 (>= s0; clipped to the profile, the
        time linear in s between samples)."""
        if self.s.size < 2 or s1 <= s0:
            return 0.0
        t0, t1 = np.interp((s0, s1), self.s, self._t)
        return float(t1 - t0)


def speed_profile(path, set_speed_mps: float, *, model: str = "paper", vehicle: VehicleParams = VehicleParams(),
                  lateral_accel_mps2: float = DEFAULT_LATERAL_ACCEL_MPS2, steering_rate_rad_s: float | None = None,
                  accel_mps2: float = 1.5, decel_mps2: float = 3.0, lane_track=None, lane_speeds=None,
                  start_speed_mps: float | None = None, ds: float = SAMPLE_DS_M) -> SpeedProfile:
    """The SpeedProfile of `path` (a geometry Path or GearedPath) for the vehicle model `model`.

    steering_rate_rad_s: the wheels' rate limit (default ActuatorParams' 0.5 rad/s).
    lane_track and lane_speeds ({lane id: speed limit m/s}) give SUMO's lane speed limits along
    the path; start_speed_mps, when given, is the speed at s = 0 the forward pass starts from."""
    set_speed_mps = check_set_speed(set_speed_mps)
    for name, value in (("lateral acceleration", lateral_accel_mps2), ("acceleration", accel_mps2),
                        ("deceleration", decel_mps2)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of m/s^2, got {value!r}")
    rate = ActuatorParams().rate_limit_rad_s if steering_rate_rad_s is None else steering_rate_rad_s
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"steering rate must be a positive number of rad/s, got {rate!r}")
    s, _x, _y, theta, kappa = path.sample(ds)
    s, theta, kappa = np.asarray(s, float), np.asarray(theta, float), np.asarray(kappa, float)
    m = vehicle_model(model, vehicle)
    phi = np.asarray(m.steering(np.clip(kappa, -vehicle.kappa_max, vehicle.kappa_max)), float)
    # the body's yaw per metre: the path's curvature, less the change of the model's slip (under
    # the paper's model the guiding point moves along theta + phi, so the body turns by
    # dtheta = dpsi - dphi)
    yaw = np.unwrap(theta) - np.asarray(m.slip(phi), float)
    caps = {"set": np.full(s.shape, set_speed_mps)}
    with np.errstate(divide="ignore"):
        turn = np.maximum(np.abs(kappa), _per_metre(yaw, s))
        caps["curvature"] = np.sqrt(lateral_accel_mps2 / turn)
        caps["sharpness"] = rate / _per_metre(phi, s)
    if lane_track is not None and lane_speeds:
        runs = np.clip(np.searchsorted(lane_track.s_start, s, side="right") - 1, 0, len(lane_track.lane_ids) - 1)
        limit = np.array([lane_speeds.get(lane, np.inf) for lane in lane_track.lane_ids], float)
        caps["lane"] = limit[runs]
    names = list(caps)
    stack = np.vstack([caps[n] for n in names])
    v = np.maximum(stack.min(axis=0), MIN_PROFILE_MPS)
    why = stack.argmin(axis=0)
    v2 = v * v
    braked = np.minimum.accumulate((v2 + 2.0 * decel_mps2 * s)[::-1])[::-1] - 2.0 * decel_mps2 * s
    start = v2[0] if start_speed_mps is None else min(v2[0], max(start_speed_mps, 0.0) ** 2)
    v2_start = np.r_[start, v2[1:]]
    accelerated = np.minimum.accumulate(v2_start - 2.0 * accel_mps2 * s) + 2.0 * accel_mps2 * s
    out = np.sqrt(np.maximum(np.minimum(braked, accelerated), MIN_PROFILE_MPS ** 2))
    reason = np.where(braked < np.minimum(accelerated, v2) - 1e-9, "brake",
                      np.where(accelerated < v2 - 1e-9, "accel", np.asarray(names)[why]))
    return SpeedProfile(s, out, tuple(reason.tolist()))


def _per_metre(values: np.ndarray, s: np.ndarray) -> np.ndarray:
    """|d values / ds| of each interval between samples, given to the samples at both of its ends."""
    if s.size < 2:
        return np.zeros(s.shape)
    slope = np.abs(np.diff(values)) / np.maximum(np.diff(s), 1e-9)
    return np.maximum(np.r_[slope, 0.0], np.r_[0.0, slope])


def lane_speeds_of(net, lane_track) -> dict[str, float]:
    """{lane id: SUMO speed limit [m/s]} of the lanes of a LaneTrack on a sumolib Net (read with
    internal edges)."""
    out = {}
    for lane in set(lane_track.lane_ids):
        try:
            out[lane] = float(net.getLane(lane).getSpeed())
        except (KeyError, AttributeError):
            continue
    return out


def plan_speed_profile(p, network, track, params, *, model: str = "paper", vehicle: VehicleParams = VehicleParams(),
                       lateral_accel_mps2: float = DEFAULT_LATERAL_ACCEL_MPS2,
                       actuator: ActuatorParams | None = None) -> SpeedProfile:
    """The ego's SpeedProfile for a planning.Plan `p` on its RoadNetwork with its LaneTrack
    `track` and its sim.safety.SpeedParams `params` (set speed, accel, decel): the steering rate
    limit is the actuator's when there is one, the lane speed limits SUMO's."""
    return speed_profile(p.path, params.set_speed_mps, model=model, vehicle=vehicle,
                         lateral_accel_mps2=lateral_accel_mps2,
                         steering_rate_rad_s=actuator.rate_limit_rad_s if actuator else None,
                         accel_mps2=params.accel_mps2, decel_mps2=PROFILE_DECEL_SHARE * params.decel_mps2,
                         lane_track=track, lane_speeds=lane_speeds_of(network.net, track))

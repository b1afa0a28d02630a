"""`GearedPath`: forward and reverse pieces joined at cusps (a multi-point turn).

Each piece is a G2 `Path` in its own direction of travel (its heading is the direction the vehicle
moves in) with a gear, +1 forward or -1 reverse. Along the whole path s is the driven arc length,
theta the vehicle's heading (the direction of travel, plus pi on reverse pieces) and kappa the
signed curvature d(theta)/ds, which is the piece's own curvature. At a cusp the position and the
vehicle's heading are continuous, the direction of travel turns by pi, and the vehicle stands still.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import GeometryError
from .path import Path, Pose

_JOIN_TOL = 1e-9


def vehicle_pose(pose: Pose, gear: int) -> Pose:
    """The vehicle's pose from the pose of travel on a piece of this gear (and back)."""
    return pose if gear > 0 else Pose(pose.x, pose.y, math.remainder(pose.theta + math.pi, 2.0 * math.pi))


class GearedPath:
    """Pieces (Path, gear) joined at cusps; the interface of `Path` where it makes sense (length,
    start_pose, end_pose, primitives, evaluate, sample, project) plus `gears`, `cusps` and
    `gear_at`. Poses and headings are the vehicle's."""

    __slots__ = ("pieces", "_offsets", "_length", "_turns")

    def __init__(self, pieces: Sequence[tuple[Path, int]]):
        pieces = tuple((p, int(g)) for p, g in pieces)
        if not pieces:
            raise GeometryError("a GearedPath needs at least one piece")
        for p, g in pieces:
            if not isinstance(p, Path) or g not in (1, -1):
                raise GeometryError(f"a GearedPath piece is (Path, +1 or -1), got ({type(p).__name__}, {g!r})")
        for (a, ga), (b, gb) in zip(pieces, pieces[1:]):
            end, start = vehicle_pose(a.end_pose, ga), vehicle_pose(b.start_pose, gb)
            gap = math.hypot(end.x - start.x, end.y - start.y)
            turn = abs(math.remainder(end.theta - start.theta, 2.0 * math.pi))
            if gap > _JOIN_TOL or turn > _JOIN_TOL:
                raise GeometryError(f"geared pieces do not join: {gap:.3g} m and {turn:.3g} rad apart")
        self.pieces = pieces
        lengths = [p.length for p, _ in pieces]
        self._offsets = np.r_[0.0, np.cumsum(lengths)]
        self._length = float(self._offsets[-1])
        # heading added to each piece's own: pi on reverse pieces, and whole turns that keep the
        # vehicle's heading continuous (unwrapped) across the cusps
        turns, prev = [], None
        for p, g in pieces:
            add = math.pi if g < 0 else 0.0
            own = p.start_pose.theta + add
            if prev is not None:
                add += 2.0 * math.pi * round((prev - own) / (2.0 * math.pi))
            turns.append(add)
            prev = p.end_pose.theta + add
        self._turns = tuple(turns)

    @property
    def length(self) -> float:
        return self._length

    @property
    def start_pose(self) -> Pose:
        p, g = self.pieces[0]
        return vehicle_pose(p.start_pose, g)

    @property
    def end_pose(self) -> Pose:
        p, g = self.pieces[-1]
        return vehicle_pose(p.end_pose, g)

    @property
    def primitives(self) -> tuple:
        return tuple(q for p, _ in self.pieces for q in p.primitives)

    @property
    def gears(self) -> tuple[int, ...]:
        return tuple(g for _, g in self.pieces)

    @property
    def offsets(self) -> np.ndarray:
        """s at the start of each piece, and the total length."""
        return self._offsets.copy()

    @property
    def cusps(self) -> np.ndarray:
        """s of each cusp (where the gear changes)."""
        return self._offsets[1:-1].copy()

    def _split(self, s: np.ndarray) -> np.ndarray:
        """Piece index of each s (a cusp belongs to the piece it ends)."""
        k = np.searchsorted(self._offsets, s, side="left") - 1
        return np.clip(k, 0, len(self.pieces) - 1)

    def gear_at(self, s):
        s = np.asarray(s, dtype=float)
        g = np.array(self.gears)[self._split(s)]
        return int(g) if g.ndim == 0 else g

    def evaluate(self, s):
        """(x, y, theta, kappa) at driven arc length(s) s; theta the vehicle's heading."""
        scalar = np.ndim(s) == 0
        s = np.atleast_1d(np.asarray(s, dtype=float))
        k = self._split(s)
        out = [np.empty(s.shape) for _ in range(4)]
        for i, (p, g) in enumerate(self.pieces):
            m = k == i
            if not m.any():
                continue
            x, y, th, kap = p.evaluate(s[m] - self._offsets[i])
            out[0][m], out[1][m], out[2][m], out[3][m] = x, y, th + self._turns[i], kap
        if scalar:
            return tuple(float(a[0]) for a in out)
        return tuple(out)

    def sample(self, ds: float):
        """(s, x, y, theta, kappa) as Path.sample, each cusp sampled (once, ending its piece)."""
        if not (isinstance(ds, (int, float)) and math.isfinite(ds) and ds > 0):
            raise GeometryError(f"sample spacing ds must be > 0 m, got {ds!r}")
        parts = []
        for i, (p, _) in enumerate(self.pieces):
            s_local = p.sample(ds)[0]
            parts.append(s_local[(1 if i else 0):] + self._offsets[i])
        s = np.concatenate(parts)
        return (s, *self.evaluate(s))

    def sample_gears(self, ds: float) -> np.ndarray:
        """The gear of each sample of `sample(ds)` (a cusp sample has the gear of the piece it ends)."""
        return self.gear_at(self.sample(ds)[0])

    def project_point(self, px: float, py: float, s_hint: float) -> tuple[float, float]:
        """Path.project_point on the piece that contains s_hint; s along the whole path."""
        i = int(self._split(np.asarray(float(s_hint))))
        s, d = self.pieces[i][0].project_point(px, py, float(s_hint) - self._offsets[i])
        return s + float(self._offsets[i]), d

    def project(self, points, s_hint=None):
        """Path.project on the piece that contains s_hint (on the nearest piece without a hint);
        s along the whole path."""
        if s_hint is not None and np.ndim(s_hint) == 0:
            i = int(self._split(np.asarray(float(s_hint))))
            s, d = self.pieces[i][0].project(points, float(s_hint) - self._offsets[i])
            return s + self._offsets[i], d
        best = None
        for i, (p, _) in enumerate(self.pieces):
            s, d = p.project(points, None if s_hint is None else np.asarray(s_hint) - self._offsets[i])
            s = np.clip(s, 0.0, p.length)
            x, y, _, _ = p.evaluate(s)
            pts = np.asarray(points, dtype=float).reshape(-1, 2)
            dist = np.hypot(pts[:, 0] - np.ravel(x), pts[:, 1] - np.ravel(y))
            cand = (np.ravel(s) + self._offsets[i], np.ravel(d), dist)
            if best is None:
                best = cand
            else:
                take = cand[2] < best[2]
                best = tuple(np.where(take, c, b) for c, b in zip(cand, best))
        s, d = best[0], best[1]
        if np.ndim(points) == 1:
            return float(s[0]), float(d[0])
        return s, d

    def __repr__(self) -> str:
        return f"GearedPath(gears={self.gears}, length={self._length:.3f})"


__all__ = ["GearedPath", "vehicle_pose"]

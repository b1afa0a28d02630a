"""Points against a polyline (a SUMO lane shape): distance to it and the arc length of the
nearest point, vectorised over the points."""

from __future__ import annotations

import numpy as np


def project_to_polyline(points, shape) -> tuple[np.ndarray, np.ndarray]:
    """(distance, offset) of each point (N, 2) to the polyline `shape` (M >= 2, 2): the distance
    to its nearest point and that point's arc length from the polyline's start."""
    points = np.atleast_2d(np.asarray(points, float))
    shape = np.asarray(shape, float)[:, :2]
    a, ab = shape[:-1], np.diff(shape, axis=0)
    seg = np.hypot(ab[:, 0], ab[:, 1])
    t = np.clip(np.einsum("nij,ij->ni", points[:, None, :] - a, ab) / np.maximum(seg * seg, 1e-12), 0.0, 1.0)
    d = np.hypot(*np.moveaxis(a + t[..., None] * ab - points[:, None, :], -1, 0))
    i = d.argmin(axis=1)
    rows = np.arange(len(points))
    start = np.concatenate(([0.0], np.cumsum(seg)))[:-1]
    return d[rows, i], start[i] + t[rows, i] * seg[i]


def nearest_point(shape: np.ndarray, point: np.ndarray) -> tuple[float, np.ndarray]:
    """The distance from one point (2,) to polyline `shape` (M >= 2, 2) and the nearest point of
    the polyline: `project_to_polyline` for a single point, without its batching (the per-step
    path)."""
    a, ab = shape[:-1], np.diff(shape, axis=0)
    t = np.clip(((point - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
    feet = a + t[:, None] * ab
    d = np.hypot(*(feet - point).T)
    j = int(d.argmin())
    return float(d[j]), feet[j]


def densified(line: np.ndarray, ds: float) -> np.ndarray:
    """Polyline `line` (N x 2) with points every `ds` m at most along each segment."""
    out = [line[:1]]
    for a, b in zip(line[:-1], line[1:]):
        n = max(int(np.ceil(np.hypot(*(b - a)) / ds)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)

"""A robot's footprint against points: inside tests, sweeps and arc rollouts.

Shared by the motor bridge's collision monitor (on the raw scan) and behavior's turn check (on the local
map): one implementation of "would the polygon touch these points". The inside test and the rollout run
on every command, so they are numba kernels (``.py_func`` is the same code uncompiled; the tests hold
the two to each other and the rollout to its pose-by-pose definition).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ROLLOUT_STEP = 0.05   # s between the poses checked along the commanded arc (2.5 cm at 0.5 m/s)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of N x 2 points."""
    pts = sorted(set(map(tuple, np.round(points, 9))))
    if len(pts) < 3:
        return np.asarray(pts, dtype=np.float64)

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.asarray(lower[:-1] + upper[:-1], dtype=np.float64)


def swept(footprint: np.ndarray, distance: float) -> np.ndarray:
    """The region the (convex hull of the) footprint covers translating ``distance`` along x (<0: back)."""
    return convex_hull(np.vstack([footprint, footprint + (distance, 0.0)]))


@njit(cache=True, inline="always")
def _inside(polygon, x, y):
    """Even-odd ray casting toward +x: is (x, y) inside the polygon (M x 2)?"""
    m = len(polygon)
    inside = False
    for i in range(m):
        ax, ay = polygon[i, 0], polygon[i, 1]
        bx, by = polygon[(i + 1) % m, 0], polygon[(i + 1) % m, 1]
        if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


@njit(cache=True)
def _points_inside(polygon, pts):
    out = np.zeros(len(pts), dtype=np.bool_)
    for j in range(len(pts)):
        out[j] = _inside(polygon, pts[j, 0], pts[j, 1])
    return out


@njit(cache=True)
def _collision_time(footprint, pts, linear, angular, steps, reach2, min_points):
    for k in range(steps + 1):
        t = k * ROLLOUT_STEP
        th = angular * t
        if abs(angular) > 1e-9:
            x, y = linear / angular * math.sin(th), linear / angular * (1.0 - math.cos(th))
        else:
            x, y = linear * t, 0.0
        c, s = math.cos(th), math.sin(th)
        hits = 0
        for j in range(len(pts)):
            dx, dy = pts[j, 0] - x, pts[j, 1] - y
            # Only a point within the footprint's circumscribed circle can be inside it.
            if dx * dx + dy * dy <= reach2 and _inside(footprint, c * dx + s * dy, -s * dx + c * dy):
                hits += 1
        if hits >= min_points:
            return t
    return -1.0


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def points_inside(polygon: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Boolean mask of the points (N x 2) inside the polygon (M x 2), by ray casting."""
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    return _points_inside(_f64(polygon), _f64(pts))


def collision_time(footprint: np.ndarray, pts: np.ndarray, linear: float, angular: float, horizon: float,
                   min_points: int) -> float | None:
    """First time (s) at which the footprint, driven at (linear, angular) from the origin, contains at
    least ``min_points`` of ``pts``; None if not within ``horizon``. The poses every ``ROLLOUT_STEP`` along
    the arc are checked in turn, the first that holds enough points ends it (it runs on every command,
    on the scan-to-motor path)."""
    if len(pts) < min_points:
        return None
    fp = _f64(footprint)
    reach2 = float(np.max(np.einsum("ij,ij->i", fp, fp))) * (1.0 + 1e-9)
    t = _collision_time(fp, _f64(pts), float(linear), float(angular), int(math.ceil(horizon / ROLLOUT_STEP)),
                        reach2, int(min_points))
    return None if t < 0.0 else float(t)


def warm_up() -> None:
    """Compile (or load from the cache) both kernels with the types the monitor and behavior pass."""
    square = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])
    collision_time(square, np.array([[0.5, 0.0]]), 0.3, 0.1, 1.0, 1)
    points_inside(square, np.zeros((1, 2)))


def grown(footprint: np.ndarray, margin: float) -> np.ndarray:
    """The polygon with each vertex moved ``margin`` farther from the origin (the base centre): a
    footprint with a margin around it (every edge moves out by at least ``margin`` times the cosine of
    its vertex's angle to the edge's normal)."""
    fp = np.asarray(footprint, dtype=np.float64)
    r = np.hypot(fp[:, 0], fp[:, 1])
    return fp * ((r + margin) / np.maximum(r, 1e-9))[:, None]

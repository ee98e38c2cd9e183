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


@njit(cache=True, inline="always")
def _mean_speed(v, target, accel, dt):
    """Mean over ``dt`` s of a speed going from ``v`` toward ``target`` at ``accel`` (inf: at once)."""
    if v == target:
        return v
    ramp = abs(target - v) / accel
    if ramp >= dt:
        return v + (0.5 if target > v else -0.5) * accel * dt
    return (0.5 * (v + target) * ramp + target * (dt - ramp)) / dt


@njit(cache=True, inline="always")
def _approach(v, target, step):
    if abs(target - v) <= step:
        return target
    return v + step if target > v else v - step


@njit(cache=True)
def _collision_time(footprint, pts, v0, w0, v1, w1, accel, alpha, steps, brake_after, reach2, min_points):
    # The pose every ROLLOUT_STEP, each step an exact arc at the step's mean speeds (exact for constant
    # speeds; a ramp's arc is approximated by one curvature per 0.05 s). The speeds go from (v0, w0)
    # toward (v1, w1), and toward (0, 0) once brake_after metres have been driven; stopped, it ends.
    x, y, th = 0.0, 0.0, 0.0
    v, w, tv, tw = v0, w0, v1, w1
    travelled, clear = 0.0, 0.0
    for k in range(steps + 1):
        t = k * ROLLOUT_STEP
        c, s = math.cos(th), math.sin(th)
        hits = 0
        for j in range(len(pts)):
            dx, dy = pts[j, 0] - x, pts[j, 1] - y
            # Only a point within the footprint's circumscribed circle can be inside it.
            if dx * dx + dy * dy <= reach2 and _inside(footprint, c * dx + s * dy, -s * dx + c * dy):
                hits += 1
        if hits >= min_points:
            return t, clear
        clear = travelled
        if travelled >= brake_after:
            tv, tw = 0.0, 0.0
            if v == 0.0 and w == 0.0:
                break
        mv = _mean_speed(v, tv, accel, ROLLOUT_STEP)
        mw = _mean_speed(w, tw, alpha, ROLLOUT_STEP)
        v = _approach(v, tv, accel * ROLLOUT_STEP)
        w = _approach(w, tw, alpha * ROLLOUT_STEP)
        if abs(mw) > 1e-9:
            x += mv / mw * (math.sin(th + mw * ROLLOUT_STEP) - s)
            y -= mv / mw * (math.cos(th + mw * ROLLOUT_STEP) - c)
        else:
            x += mv * ROLLOUT_STEP * c
            y += mv * ROLLOUT_STEP * s
        th += mw * ROLLOUT_STEP
        travelled += abs(mv) * ROLLOUT_STEP
    return -1.0, clear


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def points_inside(polygon: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Boolean mask of the points (N x 2) inside the polygon (M x 2), by ray casting."""
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    return _points_inside(_f64(polygon), _f64(pts))


def collision_time(footprint: np.ndarray, pts: np.ndarray, linear: float, angular: float, horizon: float,
                   min_points: int, start: tuple[float, float] | None = None,
                   accel: tuple[float, float] = (math.inf, math.inf)) -> float | None:
    """First time (s) at which the footprint, driven at (linear, angular) from the origin, contains at
    least ``min_points`` of ``pts``; None if not within ``horizon``. The poses every ``ROLLOUT_STEP`` along
    the arc are checked in turn, the first that holds enough points ends it (it runs on every command,
    on the scan-to-motor path). ``start``: the base's speeds now, when it is not yet at the command's;
    it then gets there at ``accel`` (m/s^2, rad/s^2), as a base that obeys its acceleration limits does."""
    return rollout(footprint, pts, linear, angular, horizon, min_points, start, accel)[0]


def rollout(footprint: np.ndarray, pts: np.ndarray, linear: float, angular: float, horizon: float,
            min_points: int, start: tuple[float, float] | None = None,
            accel: tuple[float, float] = (math.inf, math.inf),
            brake_after: float = math.inf) -> tuple[float | None, float]:
    """:func:`collision_time` of a base that, once it has driven ``brake_after`` metres, brakes to a
    stop at ``accel`` (the rollout ends when it has stopped), and the distance (m) driven to the last
    pose before the contact (or to the rollout's end; inf with fewer than ``min_points`` points:
    nothing can touch)."""
    v0, w0 = (float(linear), float(angular)) if start is None else (float(start[0]), float(start[1]))
    if len(pts) < min_points:
        return None, math.inf
    fp = _f64(footprint)
    reach2 = float(np.max(np.einsum("ij,ij->i", fp, fp))) * (1.0 + 1e-9)
    t, clear = _collision_time(fp, _f64(pts), v0, w0, float(linear), float(angular), float(accel[0]),
                               float(accel[1]), int(math.ceil(horizon / ROLLOUT_STEP)), float(brake_after),
                               reach2, int(min_points))
    return (None if t < 0.0 else float(t)), float(clear)


def warm_up() -> None:
    """Compile (or load from the cache) both kernels with the types the monitor and behavior pass."""
    square = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])
    collision_time(square, np.array([[0.5, 0.0]]), 0.3, 0.1, 1.0, 1)
    collision_time(square, np.array([[0.5, 0.0]]), 0.3, 0.1, 1.0, 1, (0.5, 0.0), (0.3, 1.7))
    points_inside(square, np.zeros((1, 2)))


def grown(footprint: np.ndarray, margin: float) -> np.ndarray:
    """The polygon with each vertex moved ``margin`` farther from the origin (the base centre): a
    footprint with a margin around it (every edge moves out by at least ``margin`` times the cosine of
    its vertex's angle to the edge's normal)."""
    fp = np.asarray(footprint, dtype=np.float64)
    r = np.hypot(fp[:, 0], fp[:, 1])
    return fp * ((r + margin) / np.maximum(r, 1e-9))[:, None]

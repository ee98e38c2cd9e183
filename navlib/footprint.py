"""A robot's footprint against points: inside tests, sweeps and arc rollouts (pure numpy).

Shared by the motor bridge's collision monitor (on the raw scan) and behavior's turn check (on the local
map): one implementation of "would the polygon touch these points".
"""

from __future__ import annotations

import math

import numpy as np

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


def points_inside(polygon: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Boolean mask of the points (N x 2) inside the polygon (M x 2), by ray casting; vectorised."""
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    x, y = pts[:, 0:1], pts[:, 1:2]
    ax, ay = polygon[:, 0], polygon[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    crosses = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = ax + (y - ay) * (bx - ax) / (by - ay)
    return np.count_nonzero(crosses & (x < xint), axis=1) % 2 == 1


def collision_time(footprint: np.ndarray, pts: np.ndarray, linear: float, angular: float, horizon: float,
                   min_points: int) -> float | None:
    """First time (s) at which the footprint, driven at (linear, angular) from the origin, contains at
    least ``min_points`` of ``pts``; None if not within ``horizon``. The poses every ``ROLLOUT_STEP`` along
    the arc are checked in one vectorised pass (it runs on every command, on the scan-to-motor path)."""
    if len(pts) < min_points:
        return None
    steps = int(math.ceil(horizon / ROLLOUT_STEP))
    poses = []
    for k in range(steps + 1):
        t = k * ROLLOUT_STEP
        th = angular * t
        if abs(angular) > 1e-9:
            x, y = linear / angular * math.sin(th), linear / angular * (1.0 - math.cos(th))
        else:
            x, y = linear * t, 0.0
        poses.append((t, x, y, math.cos(th), math.sin(th)))
    t, x, y, c, s = (np.array(col)[:, None] for col in zip(*poses))
    # Rows: times, columns: points. Only a point within the footprint's circumscribed circle of a pose can
    # be inside the footprint there: the polygon test runs on those alone.
    dx, dy = pts[None, :, 0] - x, pts[None, :, 1] - y
    reach2 = float(np.max(np.einsum("ij,ij->i", footprint, footprint))) * (1.0 + 1e-9)
    rows, cols = np.nonzero(dx * dx + dy * dy <= reach2)
    if len(rows) < min_points:
        return None
    cr, sr, dxr, dyr = c[rows, 0], s[rows, 0], dx[rows, cols], dy[rows, cols]
    local = np.column_stack([cr * dxr + sr * dyr, -sr * dxr + cr * dyr])
    hits = np.bincount(rows[points_inside(footprint, local)], minlength=len(poses)) >= min_points
    first = int(np.argmax(hits))
    return float(t[first, 0]) if hits[first] else None


def grown(footprint: np.ndarray, margin: float) -> np.ndarray:
    """The polygon with each vertex moved ``margin`` farther from the origin (the base centre): a
    footprint with a margin around it (every edge moves out by at least ``margin`` times the cosine of
    its vertex's angle to the edge's normal)."""
    fp = np.asarray(footprint, dtype=np.float64)
    r = np.hypot(fp[:, 0], fp[:, 1])
    return fp * ((r + margin) / np.maximum(r, 1e-9))[:, None]

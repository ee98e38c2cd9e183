"""Distances from points to obstacle shapes: boxes and circles by a compiled kernel, polygons in numpy.

The simulator asks for its clearance at every physics substep (five per laser period), on maps of
thousands of boxes (an MRPB map's occupied runs); numpy spent 0.1-0.3 ms a call building the
(points x shapes) arrays. The kernel walks the shapes once and skips every box that lies beyond
``limit`` (by a bound that takes no square root) before any trigonometry. ``_nearest_gaps.py_func`` is
the same code run uncompiled (the tests hold the two to each other).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .footprint import points_inside

_NO_BOXES = np.zeros((0, 5))
_NO_CIRCLES = np.zeros((0, 3))


@njit(cache=True)
def _nearest_gaps(pts, boxes, circles, limit):
    """Per point (N x 2): the least distance to any box (M x 5: cx, cy, sx, sy, yaw) or circle (K x 3:
    cx, cy, r), 0 inside one. Exact wherever it is at most ``limit``; a box whose centre lies farther
    than ``limit`` plus its half sizes is skipped (it is beyond ``limit``), so larger answers only say
    "beyond limit" (inf when every shape was skipped)."""
    out = np.full(len(pts), np.inf)
    for i in range(len(pts)):
        px, py = pts[i, 0], pts[i, 1]
        best = np.inf
        for j in range(len(boxes)):
            dx, dy = px - boxes[j, 0], py - boxes[j, 1]
            hx, hy = boxes[j, 2] / 2, boxes[j, 3] / 2
            r = limit + hx + hy               # hx + hy bounds the centre-to-corner distance: no sqrt
            if dx * dx + dy * dy > r * r:
                continue
            c, s = math.cos(boxes[j, 4]), math.sin(boxes[j, 4])
            lx = abs(c * dx + s * dy) - hx
            ly = abs(-s * dx + c * dy) - hy
            d = math.hypot(max(lx, 0.0), max(ly, 0.0))
            if d < best:
                best = d
        for j in range(len(circles)):
            d = max(math.hypot(px - circles[j, 0], py - circles[j, 1]) - circles[j, 2], 0.0)
            if d < best:
                best = d
        out[i] = best
    return out


def _points(points) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))


def nearest_gaps(points: np.ndarray, boxes: np.ndarray, circles: np.ndarray, limit: float = math.inf) -> np.ndarray:
    """Distance from each point (N x 2) to the nearest box (M x 5) or circle (K x 3), 0 inside; exact up
    to ``limit``, some value above ``limit`` beyond it. Returns N."""
    b = np.ascontiguousarray(np.asarray(boxes, dtype=np.float64).reshape(-1, 5))
    c = np.ascontiguousarray(np.asarray(circles, dtype=np.float64).reshape(-1, 3))
    return _nearest_gaps(_points(points), b, c, float(limit))


def distance_to_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance from each point (N x 2) to the nearest of the boxes (M x 5); 0 inside. Returns N."""
    return nearest_gaps(points, boxes, _NO_CIRCLES)


def distance_to_circles(points: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Distance from each point (N x 2) to the nearest circle's edge (K x 3); 0 inside. Returns N."""
    return nearest_gaps(points, _NO_BOXES, circles)


def distance_to_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance from each point (N x 2) to a simple polygon (M x 2 outline); 0 inside. Returns N."""
    pts = np.asarray(points, dtype=np.float64)
    a = np.asarray(polygon, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    ab = b - a
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    d = np.hypot(*(ap - t[..., None] * ab).transpose(2, 0, 1)).min(axis=1)
    return np.where(points_inside(a, pts), 0.0, d)        # the footprint's even-odd test, the one we have


def warm_up() -> None:
    """Compile (or load from the cache) the kernel with the types the simulator and the maps pass."""
    nearest_gaps(np.zeros((1, 2)), np.array([[1.0, 0.0, 0.5, 0.5, 0.1]]), np.array([[0.0, 1.0, 0.2]]), 1.0)

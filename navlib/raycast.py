"""Ray casting: a small numpy caster for synthetic laser scans (boxes and cylinders seen from a pose), and
``SegmentCaster``, the compiled one the simulator's laser uses (``navlib.world``).

Used by the core tests and ``bench/bench_cores.py`` to close the loop laser -> local map -> behavior ->
unicycle without a simulator process. All beams against all edges at once (beams x edges arrays), which
is plenty for scenes of a few dozen obstacles.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .geometry import box_corners

__all__ = ["box_edges", "raycast", "SegmentCaster"]


def box_edges(boxes: np.ndarray) -> np.ndarray:
    """The four edges of each box (cx, cy, sx, sy, yaw; M x 5) as segments (x0, y0, x1, y1; 4M x 4)."""
    corners = [box_corners(*b) for b in np.asarray(boxes, dtype=np.float64).reshape(-1, 5)]
    if not corners:
        return np.empty((0, 4))
    return np.array([np.concatenate((c[i], c[(i + 1) % 4])) for c in corners for i in range(4)])


def raycast(pose: tuple[float, float, float] | np.ndarray, angles: np.ndarray, segments: np.ndarray,
            circles: np.ndarray, range_max: float) -> np.ndarray:
    """Ranges from the sensor at ``pose`` (x, y, yaw) along ``angles`` (sensor frame) to the nearest of
    the line segments (K x 4) and circles (cx, cy, radius; M x 3). ``inf`` where nothing is hit before
    ``range_max`` (a laser's "no return")."""
    x, y, yaw = (float(v) for v in pose)
    angles = np.asarray(angles, dtype=np.float64)
    dx, dy = np.cos(angles + yaw), np.sin(angles + yaw)
    r = np.full(len(angles), np.inf)
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(segments):
        sx, sy = segments[:, 0], segments[:, 1]
        ex, ey = segments[:, 2] - sx, segments[:, 3] - sy
        # beam p + t d meets edge s + u e where t, u solve a 2 x 2 system (Cramer's rule)
        den = dx[:, None] * ey[None] - dy[:, None] * ex[None]
        qx, qy = sx[None] - x, sy[None] - y
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qx * ey[None] - qy * ex[None]) / den
            u = (qx * dy[:, None] - qy * dx[:, None]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        r = np.where(hit, t, np.inf).min(axis=1)
    for cx, cy, cr in np.asarray(circles, dtype=np.float64).reshape(-1, 3):
        # |p + t d - c| = cr: the nearer root of t^2 + 2 b t + c0 = 0
        b = (x - cx) * dx + (y - cy) * dy
        disc = b * b - ((x - cx) ** 2 + (y - cy) ** 2 - cr * cr)
        with np.errstate(invalid="ignore"):
            hit_t = -b - np.sqrt(disc)
        r = np.minimum(r, np.where((disc >= 0) & (hit_t > 0), hit_t, np.inf))
    r[r >= range_max] = np.inf
    return r


# --- the simulator's laser: compiled, against many segments --------------------------------------------
CELL = 0.25   # m: side of the bucket grid the segments are filed in (a ray visits ~ range / CELL buckets)


class SegmentCaster:
    """Ray casting against K segments (x0, y0, x1, y1) filed in a uniform bucket grid, plus circles,
    compiled by numba: each ray walks the buckets it crosses (Amanatides & Woo 1987) and tests only the
    segments filed there, so the cost grows with the range, not with the number of segments. The hit
    test is the same as ``raycast``'s (a beam meets an edge where the 2 x 2 system has t > 0, 0 <= u <= 1).
    """

    def __init__(self, segments: np.ndarray, cell: float = CELL):
        seg = np.ascontiguousarray(np.asarray(segments, dtype=np.float64).reshape(-1, 4))
        self.segments, self.cell = seg, float(cell)
        if len(seg):
            lo = np.minimum(seg[:, :2], seg[:, 2:]).min(axis=0)
            hi = np.maximum(seg[:, :2], seg[:, 2:]).max(axis=0)
        else:
            lo = hi = np.zeros(2)
        self.origin = lo - self.cell
        self.nx, self.ny = (int(v) for v in np.ceil((hi - self.origin) / self.cell) + 2)
        self.start, self.items = _file_segments(seg, self.origin[0], self.origin[1], self.cell, self.nx, self.ny)

    def cast(self, x: float, y: float, dirs: np.ndarray, range_max: float,
             circles: np.ndarray | None = None) -> np.ndarray:
        """Ranges (float64) along unit ``dirs`` (N x 2, world frame) from (x, y) to the nearest segment or
        circle (cx, cy, r); inf where nothing is hit within ``range_max``."""
        circ = np.zeros((0, 3)) if circles is None else np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        return self.cast_parts(np.array([[x, y, 1.0, 0.0]]), dirs, np.zeros(len(dirs), np.int64), range_max,
                               circ[None])

    def cast_parts(self, frames: np.ndarray, dirs: np.ndarray, part: np.ndarray, range_max: float,
                   circles: np.ndarray) -> np.ndarray:
        """``cast`` for rays from several frames in one call, as a sweep cast in parts (motion skew) has a
        pose and a world of its own per part: ray i leaves the frame ``frames[part[i]]`` = (x, y, cos,
        sin) of its heading (P x 4) along ``dirs[i]`` turned by that heading, and meets the circles
        ``circles[part[i]]`` (P x K x 3)."""
        return _cast(np.ascontiguousarray(frames, dtype=np.float64), np.ascontiguousarray(dirs, dtype=np.float64),
                     np.ascontiguousarray(part, dtype=np.int64), float(range_max), self.segments, self.start,
                     self.items, self.origin[0], self.origin[1], self.cell, self.nx, self.ny,
                     np.ascontiguousarray(circles, dtype=np.float64))


@njit(cache=True)
def _file_segments(seg, x0, y0, cell, nx, ny):
    """CSR of the buckets each segment's bounding box overlaps: items[start[b]:start[b + 1]]."""
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for b in range(nx * ny):
                count[b + 1] += count[b]
            fill = count[:-1].copy()
            items = np.empty(count[nx * ny], dtype=np.int64)
        for k in range(seg.shape[0]):
            ax, bx = min(seg[k, 0], seg[k, 2]), max(seg[k, 0], seg[k, 2])
            ay, by = min(seg[k, 1], seg[k, 3]), max(seg[k, 1], seg[k, 3])
            c0, c1 = int(math.floor((ax - x0) / cell)), int(math.floor((bx - x0) / cell))
            r0, r1 = int(math.floor((ay - y0) / cell)), int(math.floor((by - y0) / cell))
            for r in range(r0, r1 + 1):
                for c in range(c0, c1 + 1):
                    b = r * nx + c
                    if pass_ == 0:
                        count[b + 1] += 1
                    else:
                        items[fill[b]] = k
                        fill[b] += 1
    return count, items


@njit(cache=True)
def _cast(frames, dirs, part, range_max, seg, start, items, x0, y0, cell, nx, ny, circles):
    n = dirs.shape[0]
    out = np.full(n, np.inf)
    for i in range(n):
        p = part[i]
        ox, oy, c, s = frames[p, 0], frames[p, 1], frames[p, 2], frames[p, 3]
        dx, dy = c * dirs[i, 0] - s * dirs[i, 1], s * dirs[i, 0] + c * dirs[i, 1]
        best = np.inf
        for k in range(circles.shape[1]):
            cx, cy, cr = circles[p, k, 0], circles[p, k, 1], circles[p, k, 2]
            b = (ox - cx) * dx + (oy - cy) * dy
            disc = b * b - ((ox - cx) ** 2 + (oy - cy) ** 2 - cr * cr)
            if disc >= 0:
                t = -b - math.sqrt(disc)
                if 0 < t < best:
                    best = t
        gx, gy = (ox - x0) / cell, (oy - y0) / cell
        c, r = int(math.floor(gx)), int(math.floor(gy))
        step_c = 1 if dx > 0 else -1
        step_r = 1 if dy > 0 else -1
        inf = np.inf
        t_dx = cell / abs(dx) if dx != 0 else inf
        t_dy = cell / abs(dy) if dy != 0 else inf
        t_nx = ((c + 1 - gx) if dx > 0 else (gx - c)) * t_dx if dx != 0 else inf
        t_ny = ((r + 1 - gy) if dy > 0 else (gy - r)) * t_dy if dy != 0 else inf
        t_cell = 0.0                        # where the ray enters the current bucket
        while t_cell <= best and t_cell <= range_max:
            if 0 <= c < nx and 0 <= r < ny:
                bucket = r * nx + c
                for j in range(start[bucket], start[bucket + 1]):
                    k = items[j]
                    sx, sy = seg[k, 0], seg[k, 1]
                    ex, ey = seg[k, 2] - sx, seg[k, 3] - sy
                    den = dx * ey - dy * ex
                    if abs(den) <= 1e-12:
                        continue
                    qx, qy = sx - ox, sy - oy
                    t = (qx * ey - qy * ex) / den
                    u = (qx * dy - qy * dx) / den
                    if t > 0 and 0 <= u <= 1 and t < best:
                        best = t
            if t_nx < t_ny:
                t_cell, t_nx, c = t_nx, t_nx + t_dx, c + step_c
            else:
                t_cell, t_ny, r = t_ny, t_ny + t_dy, r + step_r
        if best <= range_max:
            out[i] = best
    return out


def warm_up() -> None:
    """Compile (or load from the cache) the caster's kernels with the types ``SegmentCaster`` passes."""
    SegmentCaster(np.array([[1.0, -1.0, 1.0, 1.0]])).cast(0.0, 0.0, np.array([[1.0, 0.0]]), 5.0)

"""FSTM, the Free Space Tracking Module (Fig. 4, Eqs. 1-3): a local planner through gaps between clusters.

Our reading, step by step (all in the base frame: x forward, y left; ``theta_paper = theta_base + 90
deg``, so the paper's ``|theta_i - 90|`` is ``|theta_base_i|`` here):

1. **Distance histogram** (Fig. 3): the local-map points within ``gap_range`` are binned by bearing
   (``histogram_bins`` bins over 360 deg, the whole local map, not only the laser's view) and the
   nearest point of each bin is kept.
2. **Clustering by distance** (Fig. 4c): walking the bins counter-clockwise, consecutive points closer
   than ``cluster_distance`` belong to one cluster. A new cluster starts where they are farther apart,
   or where the free bearings between them span half a turn or more (open space around the robot).
   ``cluster_distance`` is the robot's diameter plus twice ``min_margin``: the robot could not pass
   between points closer than that, so no gap narrower than the robot can appear.
3. **Gaps** (Fig. 4d): between the end ``p`` of cluster i and the start ``q`` of cluster i+1 lies gap i.
   Its robot-centred position G_i = (x_i, y_i, theta_i) (Eq. 1) is the middle of ``p``-``q``. A gap wider
   than ``wide_gap`` (or spanning half a turn) is an open region rather than a passage: it offers its
   two sides (a preferred clearance inside ``p`` and inside ``q``) and, if the goal direction lies within
   it, the goal direction. Only gaps in front (``|theta_i| <= 90 deg``, the paper's 0..180) are candidates.
4. **Cost and choice** (Eqs. 2, 3): ``f = k1 |theta_g - theta_i| + k2 |theta_i| + k3 |theta_i - theta_prev|``
   in radians (all three terms share the unit, so the argmin is the paper's); ``theta_g`` is the bearing
   of the global path point ``front_trigger`` ahead and ``theta_prev`` the direction chosen last cycle
   (straight ahead on the first). Candidates are tried cheapest first.
5. **Path adjustment** (Fig. 4e, f): start with the straight line robot -> G_i. While some point is
   closer to the path than the preferred clearance (radius + ``safety_margin``), take the worst one,
   P_col; find P_count, the nearest point across the path on the perpendicular through P_col (within
   two preferred clearances; if there is none, a virtual one at that distance); bend the path through
   the middle of P_col and P_count. Where P_count is so close that the middle keeps less than the
   preferred clearance, that pair is accepted at the minimum clearance (radius + ``min_margin``): it is
   a narrow passage, and its centre is the best there is. Below the minimum the candidate is rejected,
   as it is after ``adjust_iterations`` bends. The first candidate whose path clears every point wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.runtime.config import BehaviorConfig, RobotConfig

from .common import EPS, clearances, polyline_distance

_TWO_PI = 2.0 * math.pi
SLACK = 0.002          # m of clearance shortfall taken as rounding, not as a collision


@dataclass
class Histogram:
    points: np.ndarray      # nearest point of each occupied bin, CCW from -pi (M x 2)
    bearing: np.ndarray     # their bearings (M)
    rng: np.ndarray         # their distances (M)
    bins: np.ndarray        # their bin indices, increasing (M)


@dataclass
class FstmResult:
    gaps: np.ndarray                    # front candidates (x, y, theta), base frame, K x 3
    costs: np.ndarray                   # Eq. 2 for each candidate (K)
    clusters: int                       # clusters found in the histogram
    chosen: int = -1                    # index into gaps of the selected candidate, -1 if none is feasible
    path: np.ndarray | None = None      # adjusted path robot -> G (base frame), starts at (0, 0)
    subgoal: np.ndarray | None = None   # the vertex of ``path`` the robot steers to
    theta: float | None = None          # theta_t of Eq. 3 (base frame), kept as next cycle's theta_prev
    bends: int = 0                      # P_col/P_count bends the chosen path needed
    rejected: list[str] = field(default_factory=list)   # why the cheaper candidates failed

    @property
    def feasible(self) -> bool:
        return self.chosen >= 0


def distance_histogram(points: np.ndarray, cfg: BehaviorConfig, point_radius: float = 0.05) -> Histogram:
    """Nearest point per bearing bin. Each point covers the bins of a disk of ``point_radius`` (the
    local map's cell) around it, so the surface facing the robot hides what lies behind it even where
    its points are sparser than the bins (else a far face would show through and split one obstacle)."""
    r = np.hypot(points[:, 0], points[:, 1])
    sel = (r <= cfg.gap_range) & (r > EPS)
    p, r = points[sel], r[sel]
    b = np.arctan2(p[:, 1], p[:, 0])
    n = cfg.histogram_bins
    width = _TWO_PI / n
    half = np.arcsin(np.minimum(1.0, point_radius / np.maximum(r, point_radius)))
    lo = np.floor((b - half + math.pi) / width).astype(np.int64)
    count = np.minimum(np.floor((b + half + math.pi) / width).astype(np.int64) - lo + 1, n)
    owner = np.repeat(np.arange(len(p)), count)
    start = np.repeat(np.cumsum(count) - count, count)
    bins = np.mod(np.repeat(lo, count) + np.arange(len(owner)) - start, n)
    # nearest per bin: the lowest rank by range (ties: the earlier point) among the bin's entries; an
    # unbuffered minimum over the entries, cheaper than sorting them by (bin, range)
    by_range = np.argsort(r, kind="stable")
    rank = np.empty(len(p), np.intp)
    rank[by_range] = np.arange(len(p))
    nearest = np.full(n, len(p), np.intp)
    np.minimum.at(nearest, bins, rank[owner])
    occupied = (nearest < len(p)).nonzero()[0]
    keep = by_range[nearest[occupied]]
    return Histogram(points=p[keep], bearing=b[keep], rng=r[keep], bins=occupied)


def find_gaps(hist: Histogram, theta_goal: float, cfg: BehaviorConfig, robot: RobotConfig
              ) -> tuple[np.ndarray, int]:
    """Candidate gap positions (x, y, theta) in front of the robot, and the number of clusters."""
    m = len(hist.points)
    if m == 0:
        return np.empty((0, 3)), 0
    preferred, _ = clearances(cfg, robot)
    nxt = np.arange(1, m + 1)                                      # the next occupied bin, CCW
    nxt[-1] = 0
    chord = np.hypot(*(hist.points[nxt] - hist.points).T)
    free_bins = np.mod(hist.bins[nxt] - hist.bins, cfg.histogram_bins)
    free_bins[free_bins == 0] = cfg.histogram_bins                 # a single occupied bin: all around
    open_side = free_bins * (_TWO_PI / cfg.histogram_bins) >= math.pi
    span = np.mod(hist.bearing[nxt] - hist.bearing, _TWO_PI)       # from p's bearing to q's, CCW
    span = np.where(open_side & (span < math.pi / 2), span + _TWO_PI, span)
    breaks = np.flatnonzero((chord >= cfg.cluster_distance) | open_side)
    out: list[tuple[float, float]] = []
    for i in breaks:
        p, q = hist.points[i], hist.points[nxt[i]]
        if not open_side[i] and chord[i] <= cfg.wide_gap:
            out.append(((p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0))
            continue
        rp, rq = hist.rng[i], hist.rng[nxt[i]]
        side = preferred + cfg.min_margin               # slack, so the straight line to it is clear
        lo = math.asin(min(1.0, side / rp))
        hi = span[i] - math.asin(min(1.0, side / rq))
        if hi <= lo:                                   # too little room inside the edges: its middle
            if not open_side[i]:
                out.append(((p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0))
            continue
        b0 = hist.bearing[i]
        sides = [(b0 + lo, rp), (b0 + hi, rq)]
        g = math.fmod(theta_goal - b0 + _TWO_PI * 2, _TWO_PI)
        if lo < g < hi:
            sides.append((theta_goal, min(rp, rq)))
        out.extend((r * math.cos(a), r * math.sin(a)) for a, r in sides)
    if not out:
        return np.empty((0, 3)), max(1, len(breaks))
    xy = np.asarray(out)
    theta = np.arctan2(xy[:, 1], xy[:, 0])
    front = np.abs(theta) <= math.pi / 2 + EPS
    return np.column_stack((xy[front], theta[front])), max(1, len(breaks))


def gap_costs(theta: np.ndarray, theta_goal: float, theta_prev: float | None, cfg: BehaviorConfig) -> np.ndarray:
    """Eq. 2 in the base frame (radians): k1|theta_g - theta_i| + k2|theta_i - 0| + k3|theta_i - theta_prev|."""
    prev = 0.0 if theta_prev is None else theta_prev
    return (cfg.k1 * np.abs(wrap_arr(theta_goal - theta)) + cfg.k2 * np.abs(theta)
            + cfg.k3 * np.abs(wrap_arr(theta - prev)))


def wrap_arr(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


class PointSet:
    """The local-map points of one cycle, in the layout the candidates' checks want: x and y as
    contiguous float64 arrays (whole-array arithmetic on them is several times cheaper than on the N x 2
    array's strided columns) and the range of each point, computed once and shared by every candidate."""

    def __init__(self, points: np.ndarray):
        self.xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.x = np.ascontiguousarray(self.xy[:, 0])
        self.y = np.ascontiguousarray(self.xy[:, 1])
        self.r = np.hypot(self.x, self.y)

    def __len__(self) -> int:
        return len(self.x)


def _segment_distance(x: np.ndarray, y: np.ndarray, ax: float, ay: float, bx: float, by: float) -> np.ndarray:
    """Distance from the points (x, y) to the segment a-b (scalars, so numpy sees one array per step)."""
    abx, aby = bx - ax, by - ay
    l2 = abx * abx + aby * aby
    rx, ry = x - ax, y - ay
    if l2 <= EPS * EPS:
        return np.hypot(rx, ry)
    t = (rx * abx + ry * aby) / l2
    np.clip(t, 0.0, 1.0, out=t)
    return np.hypot(rx - t * abx, ry - t * aby)


def _halves_distance(x: np.ndarray, y: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance (2 x N) from the points to two segments at once, ``ends`` = (ax, ay, bx, by) x 2 as
    columns: the arithmetic of :func:`_segment_distance`, row by row, in half the numpy calls. Neither
    segment is degenerate (a bend is never placed on a vertex)."""
    ax, ay = ends[0][:, None], ends[1][:, None]
    abx, aby = ends[2][:, None] - ax, ends[3][:, None] - ay
    rx, ry = x - ax, y - ay
    t = (rx * abx + ry * aby) / (abx * abx + aby * aby)
    np.clip(t, 0.0, 1.0, out=t)
    return np.hypot(rx - t * abx, ry - t * aby)


def adjust_path(goal: np.ndarray, points: np.ndarray | PointSet, robot: RobotConfig, cfg: BehaviorConfig
                ) -> tuple[np.ndarray | None, int, str]:
    """Fig. 4e-f: bend the line robot -> ``goal`` around P_col / P_count until every point is clear.
    Returns (path or None, bends, why it failed).

    This runs up to ``adjust_iterations`` bends for every candidate tried, each a handful of whole-array
    steps over the points near the line, so it is written for the cost of numpy calls (about a
    microsecond each, whatever the array size here): the path is kept as Python lists of vertices, the
    per-segment geometry in Python floats, a segment is named by the vertex it starts at (a bend then
    renames no other segment), and the points as separate x / y arrays. ``reference.adjust_path`` is
    the same procedure written plainly; the tests check that both return the same path."""
    pset = points if isinstance(points, PointSet) else PointSet(points)
    preferred, minimum = clearances(cfg, robot)
    gx, gy = float(goal[0]), float(goal[1])
    # Only points near the straight line can matter: bends stay within a few clearances of it (the
    # result is checked against all points at the end).
    corridor = 2.0 * preferred + robot.diameter
    line_d = _segment_distance(pset.x, pset.y, 0.0, 0.0, gx, gy)
    inside = (line_d <= corridor).nonzero()[0]
    if len(inside) == 0:
        return np.array([[0.0, 0.0], [gx, gy]]), 0, ""
    x, y, d, r = pset.x[inside], pset.y[inside], line_d[inside], pset.r[inside]
    # A point already nearer than the clearance can only be asked to come no nearer. And where the robot
    # already stands closer than the preferred clearance to something (in a passage), the requirement
    # ramps from the clearance it has now up to the preferred one a robot diameter farther out: no path
    # out of a passage could clear its walls by more right away.
    need = np.minimum(preferred, r - 1e-3)
    now = float(r.min())
    if now < preferred:
        ramp = now - 1e-3 + (r - now) * (preferred - now) / robot.diameter
        need = np.minimum(need, np.maximum(ramp, min(minimum, now - 1e-3)))
    floor = np.minimum(minimum, need)
    to_goal = np.hypot(x - gx, y - gy)
    if (to_goal < floor - 1e-9).any():
        return None, 0, "gap position inside the clearance of a point"
    # G of a narrow gap is the centre of a passage: the points around it are held to what it has
    _hold_around(need, floor, to_goal, preferred)

    # the path: vertex coordinates (append-only) and, per vertex, the next one along the path (-1 at G);
    # segment s runs from vertex s to vertex following[s]
    vx, vy, following = [0.0, gx], [0.0, gy], [1, -1]
    seg = np.zeros(len(x), np.intp)                 # each point's nearest segment
    xs, ys = x.tolist(), y.tolist()                 # scalar access without numpy's per-item cost
    band_far, own_obstacle2 = 2.0 * preferred, cfg.cluster_distance ** 2
    for bends in range(cfg.adjust_iterations + 1):
        short = need - d
        k = int(short.argmax())
        if short[k] <= SLACK:
            return _verified(_path_array(vx, vy, following), pset, bends, minimum)
        if bends == cfg.adjust_iterations:
            break
        s = int(seg[k])
        ax, ay, bx, by = vx[s], vy[s], vx[following[s]], vy[following[s]]
        ux, uy = bx - ax, by - ay
        length = math.hypot(ux, uy)
        ux, uy = (ux / length, uy / length) if length > EPS else (1.0, 0.0)
        nx, ny = -uy, ux                                     # left of the segment
        # P_col is the point closest to the path (the worst violation); the bend moves away from it,
        # across the path. If the path runs *through* an obstacle (violators on both sides that are
        # nearer each other than cluster_distance), it instead goes round on the side needing the
        # smaller shift, and P_col is the violator it passes closest to there.
        on_seg = ((short > 0.0) & (seg == s)).nonzero()[0]
        offset = (x[on_seg] - ax) * nx + (y[on_seg] - ay) * ny
        mine = (xs[k] - ax) * nx + (ys[k] - ay) * ny
        if mine >= 0.0:
            other, cx, cy = on_seg[offset < 0.0], -nx, -ny           # P_col on the left: bend right
        else:
            other, cx, cy = on_seg[offset > 0.0], nx, ny
        if len(other) and ((x[other] - xs[k]) ** 2 + (y[other] - ys[k]) ** 2 < own_obstacle2).any():
            left, right = offset + need[on_seg], -offset + need[on_seg]
            if left.max() <= right.max():
                cx, cy, k = nx, ny, int(on_seg[left.argmax()])
            else:
                cx, cy, k = -nx, -ny, int(on_seg[right.argmax()])
        colx, coly = xs[k], ys[k]
        # P_count: the nearest point across the path from P_col, on the perpendicular through it (within
        # the robot's half width of it), not part of P_col's own obstacle (nearer than cluster_distance)
        rx, ry = x - colx, y - coly
        over = rx * cx + ry * cy
        band = ((over > 0.0) & (np.abs(rx * ux + ry * uy) <= robot.radius) & (over <= band_far)
                & (rx * rx + ry * ry >= own_obstacle2))
        in_band = band.nonzero()[0]
        if len(in_band):
            j = int(in_band[over[in_band].argmin()])
            half = 0.5 * math.hypot(xs[j] - colx, ys[j] - coly)
            if half < floor[k] - 1e-9 or half < floor[j] - 1e-9:
                return None, bends, f"passage {2 * half:.2f} m wide at ({colx:.2f}, {coly:.2f})"
            wx, wy = (colx + xs[j]) / 2.0, (coly + ys[j]) / 2.0
            if half < preferred + SLACK:
                # a narrow passage: its centre is the best there is; every point around it is held to
                # the clearance the centre has (at least the minimum)
                _hold_around(need, floor, np.hypot(x - wx, y - wy), preferred)
        else:
            # P_count virtual, two preferred clearances across: the bend clears P_col by the preferred
            # clearance, and every other violator within a robot diameter of it along the path too
            ox, oy = x[on_seg], y[on_seg]
            window = np.abs((ox - colx) * ux + (oy - coly) * uy) <= robot.diameter
            shift = float(((ox[window] - ax) * cx + (oy[window] - ay) * cy + need[on_seg[window]]).max()) + SLACK
            along = (colx - ax) * ux + (coly - ay) * uy
            out = max(shift, (colx - ax) * cx + (coly - ay) * cy + preferred)
            wx, wy = ax + ux * along + cx * out, ay + uy * along + cy * out
        if np.hypot((ax - wx, bx - wx), (ay - wy, by - wy)).min() < 1e-3:
            # the bend is already there: no bending helps this point any more
            if d[k] < floor[k] - SLACK:
                return None, bends, f"cannot clear ({colx:.2f}, {coly:.2f})"
            need[k] = min(need[k], d[k])
            continue
        # split segment s at the new vertex w: s now ends at w, and w's segment runs on to b
        w = len(vx)
        vx.append(wx)
        vy.append(wy)
        following.append(following[s])
        following[s] = w
        # only segment s changed: its points take the nearer half, every other point the new halves if
        # they are nearer than its own segment
        halves = _halves_distance(x, y, np.array([[ax, wx], [ay, wy], [wx, bx], [wy, by]]))
        best = halves.min(axis=0)
        renew = (seg == s) | (best < d)
        d = np.where(renew, best, d)
        seg = np.where(renew, np.where(halves[0] <= halves[1], s, w), seg)
    return None, cfg.adjust_iterations, f"no clear path after {cfg.adjust_iterations} bends"


def _hold_around(need: np.ndarray, floor: np.ndarray, dist: np.ndarray, preferred: float) -> None:
    """The points within the preferred clearance of a passage centre are held to the clearance the
    centre has (at least their floor), in place."""
    around = dist < preferred
    if around.any():
        need[around] = np.minimum(need[around], np.maximum(floor[around], dist[around] - SLACK))


def _path_array(vx: list[float], vy: list[float], following: list[int]) -> np.ndarray:
    order, v = [], 0
    while v >= 0:
        order.append(v)
        v = following[v]
    return np.array([vx, vy]).T[order]


def _verified(path: np.ndarray, pset: PointSet, bends: int, minimum: float
              ) -> tuple[np.ndarray | None, int, str]:
    """The final check against every point (the loop only looked near the straight line). Only points
    within the minimum clearance of the path's bounding box can fail it."""
    lo, hi = path.min(axis=0) - minimum, path.max(axis=0) + minimum
    near = ((pset.x > lo[0]) & (pset.x < hi[0]) & (pset.y > lo[1]) & (pset.y < hi[1])).nonzero()[0]
    if len(near):
        d, _ = polyline_distance(pset.xy[near], path)
        if (d < np.minimum(minimum, pset.r[near] - 1e-3) - SLACK).any():
            return None, bends, "the bent path leaves the region checked"
    return path, bends, ""


def free_space_tracking(points: np.ndarray, theta_goal: float, theta_prev: float | None,
                        cfg: BehaviorConfig, robot: RobotConfig, point_radius: float = 0.05) -> FstmResult:
    pset = PointSet(points)
    hist = distance_histogram(pset.xy, cfg, point_radius)
    gaps, clusters = find_gaps(hist, theta_goal, cfg, robot)
    costs = gap_costs(gaps[:, 2], theta_goal, theta_prev, cfg) if len(gaps) else np.empty(0)
    result = FstmResult(gaps=gaps, costs=costs, clusters=clusters)
    for i in np.argsort(costs, kind="stable"):
        path, bends, why = adjust_path(gaps[i, :2], pset, robot, cfg)
        if path is None:
            result.rejected.append(f"gap {math.degrees(gaps[i, 2]):+.0f} deg: {why}")
            continue
        result.chosen, result.path, result.bends = int(i), path, bends
        result.theta = float(gaps[i, 2])
        far = np.hypot(path[1:, 0], path[1:, 1]) >= robot.radius
        result.subgoal = path[1:][far][0] if far.any() else path[-1]
        break
    return result

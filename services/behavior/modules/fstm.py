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
    order = np.lexsort((r[owner], bins))
    occupied, first = np.unique(bins[order], return_index=True)
    keep = owner[order[first]]
    return Histogram(points=p[keep], bearing=b[keep], rng=r[keep], bins=occupied)


def find_gaps(hist: Histogram, theta_goal: float, cfg: BehaviorConfig, robot: RobotConfig
              ) -> tuple[np.ndarray, int]:
    """Candidate gap positions (x, y, theta) in front of the robot, and the number of clusters."""
    m = len(hist.points)
    if m == 0:
        return np.empty((0, 3)), 0
    preferred, _ = clearances(cfg, robot)
    nxt = np.roll(np.arange(m), -1)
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


def adjust_path(goal: np.ndarray, points: np.ndarray, robot: RobotConfig, cfg: BehaviorConfig
                ) -> tuple[np.ndarray | None, int, str]:
    """Fig. 4e-f: bend the line robot -> ``goal`` around P_col / P_count until every point is clear.
    Returns (path or None, bends, why it failed)."""
    preferred, minimum = clearances(cfg, robot)
    path = np.array([[0.0, 0.0], [float(goal[0]), float(goal[1])]])
    # Only points near the straight line can matter: bends stay within a few clearances of it (the
    # result is checked against all points at the end).
    corridor = 2.0 * preferred + robot.diameter
    line_d = _segment_distance(points, path[0], path[1])
    pts = points[line_d <= corridor]
    if len(pts) == 0:
        return path, 0, ""
    r = np.hypot(pts[:, 0], pts[:, 1])
    # A point already nearer than the clearance can only be asked to come no nearer. And where the robot
    # already stands closer than the preferred clearance to something (in a passage), the requirement
    # ramps from the clearance it has now up to the preferred one a robot diameter farther out: no path
    # out of a passage could clear its walls by more right away.
    rr = r
    need = np.minimum(preferred, rr - 1e-3)
    now = float(rr.min())
    if now < preferred:
        ramp = now - 1e-3 + (rr - now) * (preferred - now) / robot.diameter
        need = np.minimum(need, np.maximum(ramp, min(minimum, now - 1e-3)))
    floor = np.minimum(minimum, need)
    to_goal = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
    if (to_goal < floor - 1e-9).any():
        return None, 0, "gap position inside the clearance of a point"
    # G of a narrow gap is the centre of a passage: the points around it are held to what it has
    around = to_goal < preferred
    need[around] = np.minimum(need[around], np.maximum(floor[around], to_goal[around] - SLACK))
    d, seg = line_d[line_d <= corridor], np.zeros(len(pts), np.int64)
    for bends in range(cfg.adjust_iterations + 1):
        short = need - d
        k = int(short.argmax())
        if short[k] <= SLACK:
            return _verified(path, points, bends, minimum)
        if bends == cfg.adjust_iterations:
            break
        a, b = path[seg[k]], path[seg[k] + 1]
        u = b - a
        length = math.hypot(u[0], u[1])
        u = u / length if length > EPS else np.array([1.0, 0.0])
        normal = np.array([-u[1], u[0]])                     # left of the segment
        # P_col is the point closest to the path (the worst violation); the bend moves away from it,
        # across the path. If the path runs *through* an obstacle (violators on both sides that are
        # nearer each other than cluster_distance), it instead goes round on the side needing the
        # smaller shift, and P_col is the violator it passes closest to there.
        on_seg = np.flatnonzero((short > 0.0) & (seg == seg[k]))
        offset = (pts[on_seg] - a) @ normal
        mine = float((pts[k] - a) @ normal)
        other = on_seg[offset * (1.0 if mine >= 0.0 else -1.0) < 0.0]
        across = -normal if mine >= 0.0 else normal
        if len(other) and (((pts[other] - pts[k]) ** 2).sum(axis=1) < cfg.cluster_distance ** 2).any():
            left, right = offset + need[on_seg], -offset + need[on_seg]
            if left.max() <= right.max():
                across, k = normal, int(on_seg[left.argmax()])
            else:
                across, k = -normal, int(on_seg[right.argmax()])
        col = pts[k]
        # P_count: the nearest point across the path from P_col, on the perpendicular through it (within
        # the robot's half width of it), not part of P_col's own obstacle (nearer than cluster_distance)
        rel = pts - col
        along, over = rel @ u, rel @ across
        band = ((over > 0.0) & (np.abs(along) <= robot.radius) & (over <= 2.0 * preferred)
                & ((rel * rel).sum(axis=1) >= cfg.cluster_distance ** 2))
        if band.any():
            j = int(np.flatnonzero(band)[over[band].argmin()])
            count = pts[j]
            half = 0.5 * math.hypot(*(count - col))
            if half < floor[k] - 1e-9 or half < floor[j] - 1e-9:
                return None, bends, f"passage {2 * half:.2f} m wide at ({col[0]:.2f}, {col[1]:.2f})"
            waypoint = (col + count) / 2.0
            if half < preferred + SLACK:
                # a narrow passage: its centre is the best there is; every point around it is held to
                # the clearance the centre has (at least the minimum)
                to_w = np.hypot(pts[:, 0] - waypoint[0], pts[:, 1] - waypoint[1])
                around = to_w < preferred
                need[around] = np.minimum(need[around], np.maximum(floor[around], to_w[around] - SLACK))
        else:
            # P_count virtual, two preferred clearances across: the bend clears P_col by the preferred
            # clearance, and every other violator within a robot diameter of it along the path too
            window = on_seg[np.abs((pts[on_seg] - col) @ u) <= robot.diameter]
            shift = float(((pts[window] - a) @ across + need[window]).max()) + SLACK
            waypoint = a + u * float((col - a) @ u) + across * max(shift, float((col - a) @ across) + preferred)
        if np.hypot(*(path[seg[k]:seg[k] + 2] - waypoint).T).min() < 1e-3:
            # the bend is already there: no bending helps this point any more
            if d[k] < floor[k] - SLACK:
                return None, bends, f"cannot clear ({col[0]:.2f}, {col[1]:.2f})"
            need[k] = min(need[k], d[k])
            continue
        s_k = int(seg[k])
        path = np.insert(path, s_k + 1, waypoint, axis=0)
        # only segment s_k changed (split in two at the waypoint): update distances incrementally
        d_a = _segment_distance(pts, path[s_k], path[s_k + 1])
        d_b = _segment_distance(pts, path[s_k + 1], path[s_k + 2])
        split = seg == s_k
        seg = np.where(seg > s_k, seg + 1, seg)
        best_new = np.minimum(d_a, d_b)
        new_seg = np.where(d_a <= d_b, s_k, s_k + 1)
        d = np.where(split, np.inf, d)
        closer = best_new < d
        d = np.where(closer, best_new, d)
        seg = np.where(closer, new_seg, seg)
    return None, cfg.adjust_iterations, f"no clear path after {cfg.adjust_iterations} bends"


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    l2 = float(ab @ ab)
    rel = points - a
    if l2 <= EPS * EPS:
        return np.hypot(rel[:, 0], rel[:, 1])
    t = np.clip((rel @ ab) / l2, 0.0, 1.0)
    return np.hypot(rel[:, 0] - t * ab[0], rel[:, 1] - t * ab[1])


def _verified(path: np.ndarray, points: np.ndarray, bends: int, minimum: float
              ) -> tuple[np.ndarray | None, int, str]:
    """The final check against every point (the loop only looked near the straight line)."""
    d, _ = polyline_distance(points, path)
    r = np.hypot(points[:, 0], points[:, 1])
    if (d < np.minimum(minimum, r - 1e-3) - SLACK).any():
        return None, bends, "the bent path leaves the region checked"
    return path, bends, ""


def free_space_tracking(points: np.ndarray, theta_goal: float, theta_prev: float | None,
                        cfg: BehaviorConfig, robot: RobotConfig, point_radius: float = 0.05) -> FstmResult:
    hist = distance_histogram(points, cfg, point_radius)
    gaps, clusters = find_gaps(hist, theta_goal, cfg, robot)
    costs = gap_costs(gaps[:, 2], theta_goal, theta_prev, cfg) if len(gaps) else np.empty(0)
    result = FstmResult(gaps=gaps, costs=costs, clusters=clusters)
    for i in np.argsort(costs, kind="stable"):
        path, bends, why = adjust_path(gaps[i, :2], points, robot, cfg)
        if path is None:
            result.rejected.append(f"gap {math.degrees(gaps[i, 2]):+.0f} deg: {why}")
            continue
        result.chosen, result.path, result.bends = int(i), path, bends
        result.theta = float(gaps[i, 2])
        far = np.hypot(path[1:, 0], path[1:, 1]) >= robot.radius
        result.subgoal = path[1:][far][0] if far.any() else path[-1]
        break
    return result

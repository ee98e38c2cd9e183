"""FSTM's distance histogram (Fig. 3), gaps (Fig. 4d) and path adjustment (Fig. 4e-f) written plainly:
the statement of the procedures that ``fstm.distance_histogram``, ``fstm.find_gaps``, ``fstm.adjust_path``
and GTM's blocking check implement for speed (compiled in ``kernels``). The tests check on random clutter
that both return the same histogram, gaps and paths, and ``bench/bench_cores.py`` times the behavior
core with this one beside the fast one.

Both compute every dot product as ``x0 * y0 + x1 * y1`` (:func:`_dot`), not with ``@``: numpy hands
``@`` to BLAS, whose kernels fuse multiply-adds, so the two routines' arithmetic would differ in the
last bit, and the procedure has exact ties (a point nearest to a new vertex is as near to both halves
of the split segment) that the last bit decides.
"""

from __future__ import annotations

import math

import numpy as np

from services.runtime.config import BehaviorConfig, RobotConfig

from .common import EPS, clearances, polyline_distance, to_base
from .fstm import _TWO_PI, SLACK, FstmResult, Histogram, gap_costs
from .gtm import GtmResult, PlanTracker, _point_to_base, path_violations


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of 2-vectors (N x 2 or 2), as two products and one sum."""
    return a[..., 0] * b[0] + a[..., 1] * b[1]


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
        offset = _dot(pts[on_seg] - a, normal)
        mine = float(_dot(pts[k] - a, normal))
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
        along, over = _dot(rel, u), _dot(rel, across)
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
            window = on_seg[np.abs(_dot(pts[on_seg] - col, u)) <= robot.diameter]
            shift = float((_dot(pts[window] - a, across) + need[window]).max()) + SLACK
            waypoint = a + u * float(_dot(col - a, u)) + across * max(shift, float(_dot(col - a, across)) + preferred)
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
    l2 = float(_dot(ab, ab))
    rel = points - a
    if l2 <= EPS * EPS:
        return np.hypot(rel[:, 0], rel[:, 1])
    t = np.clip(_dot(rel, ab) / l2, 0.0, 1.0)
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


def goal_tracking(tracker: PlanTracker, pose: tuple[float, float, float], points: np.ndarray,
                  cfg: BehaviorConfig, robot: RobotConfig) -> GtmResult:
    """GTM (``gtm.goal_tracking``) with the blocking check written plainly in numpy: the points near the
    check path and within front_trigger that :func:`gtm.path_violations` flags."""
    s, offset = tracker.project((pose[0], pose[1]))
    far = min(s + cfg.front_trigger, tracker.length)
    ahead = min(s + cfg.lookahead, tracker.length)
    target = _point_to_base(tracker.point_at(ahead), pose)
    far_pt = _point_to_base(tracker.point_at(far), pose)
    rest = to_base(tracker.between(ahead, far), pose) if far > ahead + EPS else np.empty((0, 2))
    check = np.vstack(([0.0, 0.0], target, rest))
    _, minimum = clearances(cfg, robot)
    blocked_at = math.inf
    if len(points):
        # only points within the minimum clearance of the check path's bounding box can block it
        lo, hi = check.min(axis=0) - minimum, check.max(axis=0) + minimum
        x, y = points[:, 0], points[:, 1]
        near = points[(x > lo[0]) & (x < hi[0]) & (y > lo[1]) & (y < hi[1])]
        near = near[np.hypot(near[:, 0], near[:, 1]) <= cfg.front_trigger + minimum]
        if len(near):
            bad = path_violations(near, check, minimum)
            if bad.any():
                blocked_at = float(np.hypot(near[bad, 0], near[bad, 1]).min())
    return GtmResult(target=target, goal_direction=math.atan2(far_pt[1], far_pt[0]), check_path=check,
                     blocked=blocked_at < math.inf, blocked_at=blocked_at,
                     distance_left=tracker.length - s + offset)

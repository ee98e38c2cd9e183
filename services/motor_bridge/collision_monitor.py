"""An independent collision monitor: the last check on every command before it reaches the base.

Fed only by the raw laser ``scan`` (not the local map, not behavior), the way Nav2's collision monitor
works (nav2_collision_monitor README: stop, slowdown and approach models, most aggressive wins):

- **stop** zone: the robot footprint swept ``stop_distance`` in the direction of travel. ``min_points``
  scan points inside it and the linear velocity becomes 0 (turning stays possible; see approach).
- **slowdown** zone: the footprint swept ``slowdown_distance`` ahead: the linear speed is capped at
  ``slowdown_speed`` (Nav2's "limit" flavour of slowdown: a slow approach stays untouched).
- **approach**: the command is rolled out as an arc for ``time_before_collision`` seconds; if the
  footprint would touch ``min_points`` points after ``t_c`` seconds, both velocities are scaled by
  ``t_c / time_before_collision`` so the robot always stays that long from contact. Touching now = stop.
- a scan older than ``scan_timeout`` (or none yet) is no evidence of free space: stop.

Pure: numpy, no zenoh, no clock (``now`` is the caller's receive clock). Points are in the base frame:
each scan's returns are placed by the scan's own ``sensor_pose`` (the laser's mount).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from services.runtime.config import CollisionMonitorConfig, RobotConfig

ROLLOUT_STEP = 0.05   # s between the poses checked along the commanded arc (2.5 cm at 0.5 m/s)


@dataclass(frozen=True)
class Action:
    linear: float
    angular: float
    action: str        # "none", "stop", "slowdown", "approach", "no_scan", "disabled"
    scale: float       # the factor applied to the linear speed (1 = untouched)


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


def scan_points(angle_min: float, angle_increment: float, ranges: np.ndarray, range_min: float,
                range_max: float, sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The returns of a scan as N x 2 points in the base frame (the laser at ``sensor_pose`` = x, y, yaw in
    the base frame, the scan's own ``sensor_pose``); no-returns dropped."""
    r = np.asarray(ranges, dtype=np.float64)
    a = angle_min + angle_increment * np.arange(len(r))
    ok = np.isfinite(r) & (r >= range_min) & (r < range_max)
    lx, ly, lyaw = sensor_pose
    return np.column_stack([lx + r[ok] * np.cos(a[ok] + lyaw), ly + r[ok] * np.sin(a[ok] + lyaw)])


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


class CollisionMonitor:
    def __init__(self, robot: RobotConfig, cfg: CollisionMonitorConfig):
        self.cfg = cfg
        self.footprint = np.asarray(robot.footprint_polygon(), dtype=np.float64)
        self.reach = robot.radius
        self.stop_ahead = swept(self.footprint, cfg.stop_distance)
        self.stop_behind = swept(self.footprint, -cfg.stop_distance)
        self.slow_ahead = swept(self.footprint, cfg.slowdown_distance)
        self.slow_behind = swept(self.footprint, -cfg.slowdown_distance)
        self.points = np.zeros((0, 2))
        self.scan_at: float | None = None
        self.actions: Counter[str] = Counter()
        self.last = Action(0.0, 0.0, "none", 1.0)

    def scan(self, now: float, pts: np.ndarray) -> None:
        """A new scan (points in the base frame) received at ``now``. Far points are never relevant."""
        cfg = self.cfg
        keep = self.reach + max(cfg.slowdown_distance, cfg.stop_distance) + 2.0 * cfg.time_before_collision
        self.points = pts[np.hypot(pts[:, 0], pts[:, 1]) < keep] if len(pts) else pts
        self.scan_at = now

    def limit(self, now: float, linear: float, angular: float) -> Action:
        """The command after the monitor: what to send, and what it did."""
        act = self._decide(now, linear, angular)
        self.actions[act.action] += 1
        self.last = act
        return act

    def _decide(self, now: float, linear: float, angular: float) -> Action:
        cfg = self.cfg
        if not cfg.enabled:
            return Action(linear, angular, "disabled", 1.0)
        if linear == 0.0 and angular == 0.0:
            return Action(0.0, 0.0, "none", 1.0)
        if self.scan_at is None or now - self.scan_at > cfg.scan_timeout or now < self.scan_at - cfg.scan_timeout:
            return Action(0.0, 0.0, "no_scan", 0.0)
        pts, n = self.points, cfg.min_points
        v, w, action = linear, angular, "none"
        if v != 0.0:
            stop_zone, slow_zone = (self.stop_ahead, self.slow_ahead) if v > 0 else (self.stop_behind, self.slow_behind)
            if np.count_nonzero(points_inside(stop_zone, pts)) >= n:
                v, action = 0.0, "stop"
            elif abs(v) > cfg.slowdown_speed and np.count_nonzero(points_inside(slow_zone, pts)) >= n:
                v, action = math.copysign(cfg.slowdown_speed, v), "slowdown"
        t_c = collision_time(self.footprint, pts, v, w, cfg.time_before_collision, n) if (v or w) else None
        if t_c is not None:
            ratio = t_c / cfg.time_before_collision
            v, w = v * ratio, w * ratio
            action = "stop" if ratio == 0.0 else "approach" if action == "none" else action
        scale = abs(v / linear) if linear else 1.0
        return Action(v, w, action, scale)

"""An independent collision monitor: the last check on every command before it reaches the base.

Fed only by the raw laser ``scan`` (not the local map, not behavior), the way Nav2's collision monitor
works (nav2_collision_monitor README: stop, slowdown and approach models, most aggressive wins):

- **stop** zone: the robot footprint swept ``stop_distance`` in the direction of travel. ``min_points``
  scan points inside it and the linear velocity becomes 0 (turning stays possible; see approach).
- **slowdown** zone: the footprint swept ``slowdown_distance`` ahead: the linear speed is capped at
  ``slowdown_speed`` (Nav2's "limit" flavour of slowdown: a slow approach stays untouched).
- **approach**: the command is rolled out as an arc for ``T`` seconds; if the footprint would touch
  ``min_points`` points after ``t_c`` seconds, both velocities are scaled by ``t_c / T`` so the robot
  always stays that long from contact. Touching now = stop. ``T`` is ``time_before_collision`` (Nav2's
  fixed horizon), or the time the base needs to brake from the command's speed at
  ``robot.max_linear_accel`` if that is longer (ours): a gently braking base (the Pioneer's 0.3 m/s^2
  needs 2 s from 0.6 m/s) is slowed while it can still stop; for the paper robot and the Jackal the
  fixed horizon is the longer at every speed they reach, so nothing changes for them.
- a scan older than ``scan_timeout`` (or none yet) is no evidence of free space: stop.
- a circular robot (no ``robot.footprint``) turning on the spot sweeps no ground, so that is not checked
  (ours). Its polygon here is the 16-gon around the circle, whose corners reach 2 % beyond it: a robot
  1 cm from a wall, with 1 cm of range noise, saw points inside that ring on most scans and could not
  turn away from the wall (MRPB shopping_mall_partially_unknown_1 sat 47 s so, then failed).

Pure: numpy and the footprint's numba kernels, no zenoh, no clock (``now`` is the caller's receive
clock). Points are in the base frame: each scan's returns are placed by the scan's own ``sensor_pose``
(the laser's mount).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from navlib import footprint
from navlib.footprint import collision_time, points_inside, swept
from services.runtime.config import CollisionMonitorConfig, RobotConfig


@dataclass(frozen=True)
class Action:
    linear: float
    angular: float
    action: str        # "none", "stop", "slowdown", "approach", "no_scan", "disabled"
    scale: float       # the factor applied to the linear speed (1 = untouched)


class CollisionMonitor:
    def __init__(self, robot: RobotConfig, cfg: CollisionMonitorConfig):
        self.cfg = cfg
        self.footprint = np.asarray(robot.footprint_polygon(), dtype=np.float64)
        self.circle = not robot.footprint
        self.reach = robot.radius
        self.decel = float(robot.max_linear_accel)
        self.horizon_max = self.horizon(robot.max_linear)
        self.stop_ahead = swept(self.footprint, cfg.stop_distance)
        self.stop_behind = swept(self.footprint, -cfg.stop_distance)
        self.slow_ahead = swept(self.footprint, cfg.slowdown_distance)
        self.slow_behind = swept(self.footprint, -cfg.slowdown_distance)
        self.points = np.zeros((0, 2))
        self.scan_at: float | None = None
        self.actions: Counter[str] = Counter()
        self.last = Action(0.0, 0.0, "none", 1.0)
        footprint.warm_up()        # compile (or load) the kernels now, not on the first command

    def scan(self, now: float, pts: np.ndarray) -> None:
        """A new scan (points in the base frame) received at ``now``. Far points are never relevant."""
        cfg = self.cfg
        keep = self.reach + max(cfg.slowdown_distance, cfg.stop_distance) + 2.0 * self.horizon_max
        self.points = pts[np.hypot(pts[:, 0], pts[:, 1]) < keep] if len(pts) else pts
        self.scan_at = now

    def horizon(self, linear: float) -> float:
        """The approach check's horizon for a command of ``linear`` m/s: ``time_before_collision``, or the
        braking time ``|linear| / max_linear_accel`` if longer."""
        return max(self.cfg.time_before_collision, abs(linear) / self.decel)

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
        horizon = self.horizon(v)
        turn_of_a_circle = v == 0.0 and self.circle
        t_c = collision_time(self.footprint, pts, v, w, horizon, n) if (v or w) and not turn_of_a_circle else None
        if t_c is not None:
            ratio = t_c / horizon
            v, w = v * ratio, w * ratio
            action = "stop" if ratio == 0.0 else "approach" if action == "none" else action
        scale = abs(v / linear) if linear else 1.0
        return Action(v, w, action, scale)

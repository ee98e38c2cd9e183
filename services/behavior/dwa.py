"""The baseline: a Dynamic Window Approach controller (Fox, Burgard, Thrun 1997) as a pure core.

Same interface as :class:`services.behavior.core.BehaviorCore` (``set_goal``, ``set_plan``,
``clear_goal``, ``step`` -> :class:`Decision`), same local map, same robot limits and same global plan,
so the two controllers run on identical worlds and differ only in how they turn the local map into
(v, w). Selected with ``behavior --controller dwa`` (config ``behavior.controller: dwa``).

One cycle, as in the paper:

1. **Dynamic window.** The velocities reachable within one control period from the last command under
   the acceleration limits (``robot.max_linear_accel``, ``robot.max_angular_accel``), intersected with
   the velocity limits, sampled on a ``linear_samples`` x ``angular_samples`` grid (the window's
   corners and the current command are always among them).
2. **Arcs.** Each (v, w) is a circular arc of curvature w / v, checked for ``arc_length`` metres every
   ``arc_step``: the robot's edge clearance to the local-map points is looked up along it (a KD-tree
   over the points). Fox's *dist* is the arc length before the clearance drops below ``dist_margin``.
3. **Admissible velocities.** An arc whose clearance drops below ``behavior.min_margin`` at arc
   length L is kept only if the robot can brake before it: ``v^2 <= 2 * a_brake * (L - arc_step)``
   (Fox's condition ``v <= sqrt(2 dist v_b)``). Turning on the spot is admissible unless the robot
   already touches something.
4. **Objective.** ``G = heading_weight * heading + dist_weight * dist + velocity_weight *
   velocity``, each term scaled to [0, 1] by a fixed bound: heading = 1 - |bearing of the target seen
   from the pose after ``heading_time`` s on the arc| / pi, where the target is ``lookahead`` metres
   along the global plan (the straight line to the goal without one); dist = min(dist, ``dist_cap``) /
   ``dist_cap`` (0 for turning on the spot: it goes nowhere); velocity = v / v_max.
   (Fox normalises each term over the window instead; that amplifies differences of millimetres
   when every arc is clear, which made the robot crawl between poles, so fixed bounds are used.)

Replanning (what move_base's global planner does with the obstacle layer, so the baseline is not
stuck with a plan through an unmapped obstacle): when the plan ahead passes within the robot's radius of
a local-map point, or the robot made no progress for ``stuck_time``, the local-map points within
``register_range`` are sent to the planner, at most every ``replan_period`` seconds (by stamps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from navlib.geometry import from_frame, to_frame
from schemas import Module, NavState
from services.runtime.config import NavConfig

from .core import Decision, Replanner
from .modules.common import finite_points, strip_width, warm_up, front_distance, polyline_distance
from .modules.gtm import GoalHolder, PlanTracker

_NO_GAPS = np.empty((0, 3), np.float32)


@dataclass
class Window:
    """The sampled dynamic window of one cycle, and what the rollouts found."""

    v: np.ndarray               # (K,) linear velocities
    w: np.ndarray               # (K,) angular velocities
    clearance: np.ndarray       # (K,) least edge clearance along the checked arc (now, on the spot), m
    admissible: np.ndarray      # (K,) bool
    heading: np.ndarray         # (K,) pi - |target bearing| at heading_time, rad
    score: np.ndarray           # (K,) objective, -inf where inadmissible


class DWACore(GoalHolder):
    """Dynamic Window Approach with the :class:`BehaviorCore` interface (module ``DWA``)."""

    def __init__(self, cfg: NavConfig, replanner: Replanner | None = None):
        self.cfg = cfg
        self.robot = cfg.robot
        self.b = cfg.behavior
        self.p = cfg.dwa          # the ``dwa:`` section of the configuration
        self.replanner = replanner
        self.margin = self.b.min_margin
        warm_up()                  # the shared kernels (front distance, plan projection), compiled now
        self.clear_goal()

    # --- inputs ----------------------------------------------------------------------------------------
    def _reset_navigation(self) -> None:
        self.module = Module.IDLE
        self.command = (0.0, 0.0)             # the last (v, w) sent: the centre of the next window
        self._last_stamp: float | None = None
        self._last_replan = -math.inf
        self._best_left = math.inf            # least distance left seen, and when (stuck detection)
        self._best_left_at: float | None = None
        self._succeeded = False
        self._line: PlanTracker | None = None
        self.last_window: Window | None = None

    # --- the cycle -------------------------------------------------------------------------------------
    def step(self, stamp: float, pose: tuple[float, float, float], points: np.ndarray,
             resolution: float, velocity: tuple[float, float] | None = None) -> Decision:
        """One decision; ``resolution`` (the local map's cell) is part of the controller contract, unused here.
        ``velocity`` (the base's measured speeds) too: the window centres on the last command, as before."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        pts = finite_points(points)
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= self.p.points_range]
        previous = self.module
        front = front_distance(pts, strip_width(self.b, self.robot), self.robot.radius, self.b.front_trigger)
        dt = self.p.period if self._last_stamp is None else min(max(stamp - self._last_stamp, 1e-3),
                                                                 self.p.max_period)
        self._last_stamp = stamp

        if self.goal is None:
            return self._stop(previous, Module.IDLE, "no goal", front, NavState.IDLE, 0.0)
        if self.failed:
            return self._stop(previous, Module.IDLE, self.failed, front, NavState.FAILED, 0.0)
        arrived = self.arrival(pose)
        if arrived is not None:
            return self._stop(previous, Module.IDLE, arrived[1], front, arrived[0], arrived[2])

        self.module = Module.DWA
        tracker = self._tracker(pose)
        s, offset = tracker.project(pose[:2])
        left = tracker.length - s + offset
        replanned = self._maybe_replan(stamp, pose, pts, tracker, s, left)
        if replanned:
            tracker = self._tracker(pose)
            s, offset = tracker.project(pose[:2])
            left = tracker.length - s + offset
        target_map = tracker.point_at(s + self.p.lookahead)
        if left <= self.p.lookahead:
            target_map = np.array(self.goal[:2])
        target = to_frame(target_map[None, :], pose)[0]

        win = self.evaluate(pts, target, dt)
        self.last_window = win
        k = int(np.argmax(win.score))
        v, w = float(win.v[k]), float(win.w[k])
        self.command = (v, w)
        n_ok = int(win.admissible.sum())
        reason = (f"v {v:.2f} w {w:+.2f}: clearance {win.clearance[k]:.2f} m, heading error "
                  f"{math.degrees(math.pi - win.heading[k]):.0f} deg ({n_ok}/{len(win.v)} admissible)")
        if replanned:
            reason = "replanned; " + reason
        return Decision(v, w, Module.DWA, previous, "", reason, (float(target[0]), float(target[1])),
                        _NO_GAPS, front, NavState.ACTIVE, max(0.0, left))

    # --- the window ------------------------------------------------------------------------------------
    def window(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The sampled (v, w) pairs reachable within ``dt`` of the last command."""
        r = self.robot
        v0, w0 = self.command
        v_min = max(r.min_linear, self.p.min_linear)     # what the base allows and what DWA samples
        v_lo = max(v_min, v0 - r.max_linear_accel * dt)
        v_hi = min(r.max_linear, v0 + r.max_linear_accel * dt)
        w_lo = max(-r.max_angular, w0 - r.max_angular_accel * dt)
        w_hi = min(r.max_angular, w0 + r.max_angular_accel * dt)
        if v_lo > v_hi:          # a command outside the limits (limits changed): come back to them
            v_lo = v_hi = min(max(v0, v_min), r.max_linear)
        if w_lo > w_hi:
            w_lo = w_hi = min(max(w0, -r.max_angular), r.max_angular)
        vs = np.unique(np.concatenate((np.linspace(v_lo, v_hi, self.p.linear_samples), [min(max(v0, v_lo), v_hi)])))
        ws = np.unique(np.concatenate((np.linspace(w_lo, w_hi, self.p.angular_samples), [min(max(w0, w_lo), w_hi)],
                                       [0.0] if w_lo <= 0.0 <= w_hi else [])))
        vv, ww = np.meshgrid(vs, ws, indexing="ij")
        return vv.ravel(), ww.ravel()

    def arcs(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each moving (v, w)'s arc as (K, M, 2) base-frame points every ``arc_step`` metres up to
        ``arc_length``, and the arc lengths (M,). The geometry depends on the curvature w / v only, so
        a slow arc is judged on the same stretch of floor as a fast one (Fox's dist is along the arc)."""
        s = np.arange(1, int(math.ceil(self.p.arc_length / self.p.arc_step)) + 1) * self.p.arc_step
        moving = np.abs(v) > 1e-9
        kappa = np.where(moving, w / np.where(moving, v, 1.0), 0.0)
        ks = kappa[:, None] * s[None, :]
        straight = np.abs(kappa) < 1e-6
        k_safe = np.where(straight, 1.0, kappa)[:, None]
        x = np.where(straight[:, None], s[None, :], np.sin(ks) / k_safe)
        y = np.where(straight[:, None], 0.0, (1.0 - np.cos(ks)) / k_safe)
        return np.stack((x, y), axis=-1), s

    def pose_after(self, v: np.ndarray, w: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, yaw) in the base frame after holding each (v, w) for ``t`` seconds."""
        th = w * t
        straight = np.abs(w) < 1e-6
        w_safe = np.where(straight, 1.0, w)
        x = np.where(straight, v * t, v / w_safe * np.sin(th))
        y = np.where(straight, 0.0, v / w_safe * (1.0 - np.cos(th)))
        return x, y, th

    def evaluate(self, pts: np.ndarray, target: np.ndarray, dt: float) -> Window:
        v, w = self.window(dt)
        arcs, s = self.arcs(v, w)
        K, M, _ = arcs.shape
        radius = self.robot.radius
        if len(pts):
            tree = cKDTree(pts)
            d, _ = tree.query(arcs.reshape(-1, 2), k=1, distance_upper_bound=radius + self.p.dist_margin + 0.5)
            edge = np.minimum(d.reshape(K, M), 1e3) - radius
            now_clear = float(np.minimum(tree.query([0.0, 0.0], k=1)[0], 1e3)) - radius
        else:
            edge = np.full((K, M), 1e3)
            now_clear = 1e3
        moving = np.abs(v) > 1e-9

        def first_below(threshold: float) -> np.ndarray:
            below = edge < threshold
            return np.where(below.any(axis=1), s[below.argmax(axis=1)], np.inf)

        s_hit = first_below(self.margin)            # where the robot would touch (with min_margin)
        s_dist = first_below(self.p.dist_margin)    # Fox's dist: how far the arc stays clear
        clearance = np.where(moving, edge.min(axis=1), now_clear)
        # Fox's admissibility: the robot can brake to rest before the arc brings it within the margin.
        brake = self.robot.max_linear_accel
        admissible = v * v <= 2.0 * brake * np.maximum(s_hit - self.p.arc_step, 0.0)
        # Turning on the spot sweeps nothing new for a circle: admissible unless already inside.
        admissible |= ~moving & (now_clear >= 0.0)
        px, py, pth = self.pose_after(v, w, self.p.heading_time)
        bearing = np.arctan2(target[1] - py, target[0] - px) - pth
        bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
        heading = math.pi - np.abs(bearing)
        # standing still goes nowhere: no dist credit (heading and velocity decide when to turn on the spot)
        dist_term = np.where(moving, np.minimum(s_dist, self.p.dist_cap) / self.p.dist_cap, 0.0)
        vel_term = np.maximum(v, 0.0) / max(self.robot.max_linear, 1e-9)
        score = np.full(K, -np.inf)
        if admissible.any():
            ok = admissible
            score[ok] = (self.p.heading_weight * heading[ok] / math.pi
                         + self.p.dist_weight * dist_term[ok]
                         + self.p.velocity_weight * vel_term[ok])
        else:
            # Nothing admissible (already inside the margin while moving): the hardest brake, no turn.
            score[np.lexsort((np.abs(w), v))[0]] = 0.0
        return Window(v=v, w=w, clearance=clearance, admissible=admissible, heading=heading, score=score)

    # --- helpers ---------------------------------------------------------------------------------------
    def _stop(self, previous: Module, module: Module, reason: str, front: float, nav: NavState,
              left: float) -> Decision:
        self.module = module
        self.command = (0.0, 0.0)
        return Decision(0.0, 0.0, module, previous, "", reason, None, _NO_GAPS, front, nav, left)

    def _maybe_replan(self, stamp: float, pose, pts: np.ndarray, tracker: PlanTracker, s: float,
                      left: float) -> bool:
        if left < self._best_left - 0.2 or self._best_left_at is None:
            self._best_left, self._best_left_at = left, stamp
        if self.replanner is None or not len(pts) or stamp - self._last_replan < self.p.replan_period:
            return False
        ahead = to_frame(tracker.between(s, s + self.p.register_range), pose)
        blocked = len(ahead) > 0 and bool((polyline_distance(pts, ahead)[0] < self.robot.radius).any())
        stuck = stamp - self._best_left_at >= self.p.stuck_time
        if not (blocked or stuck):
            return False
        self._last_replan = stamp
        near = pts[np.hypot(pts[:, 0], pts[:, 1]) <= self.p.register_range]
        try:
            path = self.replanner(pose, from_frame(near, pose).astype(np.float32))
        except Exception:            # a timeout or a broken planner: keep the old plan, retry later
            return False
        if path is None or len(path) == 0:
            return False
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] < 2 or not np.isfinite(path).all():
            return False
        self._plan = PlanTracker(path)
        self._best_left, self._best_left_at = math.inf, stamp
        return True



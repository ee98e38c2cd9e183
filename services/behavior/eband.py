"""An elastic band (Quinlan and Khatib 1993; the paper's ref. [6]) deforming the global plan, as a pure
core. (No maintained Python library implements one: PyPI has no ``eband``/``elastic-band`` package;
ROS's ``eband_local_planner`` is C++ for ROS 1.)

Selected with ``--controller eband`` (config ``behavior.controller: eband``, parameters in ``eband:``).

- **Bubbles.** The band is a chain of bubbles b_0 .. b_N (map frame) from the robot along the plan for
  ``band_length`` metres. A bubble's radius rho(b) is the free space around it: the distance from b to
  the nearest local-map point minus the robot radius (the region the robot's centre can move in without
  touching), capped at ``rho_max``.
- **Forces** (Quinlan and Khatib's two): the internal contraction
  ``f_c = k_c ((b_{i-1} - b_i) / |b_{i-1} - b_i| + (b_{i+1} - b_i) / |b_{i+1} - b_i|)`` pulls the band
  straight; the external repulsion ``f_r = k_r (rho_0 - rho) grad(rho)`` for rho < rho_0 pushes bubbles
  away from obstacles (grad(rho) by central differences of ``grad_step``). The component along the band
  is removed (it only slides bubbles along the band), and each bubble moves by ``step * rho * f``
  (bubbles move further where there is room), ``iterations`` times per cycle. b_0 (the robot) and
  b_N (on the plan) are fixed.
- **Keeping the band connected.** Where two neighbours do not overlap by ``overlap``
  (``|b_i - b_{i+1}| > overlap * (rho_i + rho_{i+1})``) a bubble is inserted between them; a bubble whose
  neighbours already overlap that way is removed. Bubbles are kept at most ``max_spacing`` apart (so the
  free-space band still follows the plan's bends) and at least ``min_spacing``.
- **A broken band** (Quinlan and Khatib: the band is kept by the planner when it cannot be deformed
  out of collision): when a bubble has stayed in collision (rho <= 0) for ``broken_time`` seconds, the
  local-map points within ``register_range`` go to the planner (at most every ``replan_period`` s, by
  stamps, as the DWA baseline does), and the band restarts on the new plan.
- **Tracking** (ours, a simple controller): the robot aims at the band's point ``lookahead`` metres
  along it, or nearer when the straight chord to that point would bring the robot within
  ``behavior.min_margin`` of a point (at a corner the chord cuts through it), with the selector's motion
  law (:func:`modules.common.drive_to`: w from the heading error, v
  from the front distance, the heading error and the clearance), so the band alone decides the route.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from navlib.geometry import from_frame, to_frame
from schemas import Module

from .baseline import PathFollower, Steer
from .modules.common import drive_to, nearest_clearance
from .modules.gtm import PlanTracker


def bubble_radius(tree: cKDTree | None, xy: np.ndarray, robot_radius: float, rho_max: float) -> np.ndarray:
    """rho: distance to the nearest point minus the robot radius, capped at ``rho_max`` (M,)."""
    if tree is None:
        return np.full(len(xy), rho_max)
    d, _ = tree.query(xy, k=1, distance_upper_bound=rho_max + robot_radius)
    return np.minimum(np.minimum(d, 1e9) - robot_radius, rho_max)


class Band:
    """The bubbles of the elastic band and their update (map frame, numpy)."""

    def __init__(self, xy: np.ndarray):
        self.xy = np.asarray(xy, dtype=np.float64).copy()

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum()) if len(self.xy) > 1 else 0.0

    def forces(self, rho: np.ndarray, grad: np.ndarray, k_c: float, k_r: float, rho_0: float) -> np.ndarray:
        """The total force on each inner bubble with its component along the band removed (N x 2; the
        ends get 0)."""
        b = self.xy
        f = np.zeros_like(b)
        if len(b) < 3:
            return f
        prev, nxt = b[:-2] - b[1:-1], b[2:] - b[1:-1]
        unit = lambda v: v / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)[:, None]   # noqa: E731
        f_c = k_c * (unit(prev) + unit(nxt))
        push = np.where(rho[1:-1] < rho_0, k_r * (rho_0 - rho[1:-1]), 0.0)
        f_r = push[:, None] * grad[1:-1]
        total = f_c + f_r
        t = unit(b[2:] - b[:-2])
        total -= (total * t).sum(axis=1)[:, None] * t
        f[1:-1] = total
        return f

    def maintain(self, rho: np.ndarray, overlap: float, min_spacing: float, max_spacing: float) -> bool:
        """Insert bubbles where neighbours do not overlap, remove redundant ones; True if changed."""
        b = self.xy
        keep = [b[0]]
        rk = [rho[0]]
        changed = False
        i = 1
        while i < len(b) - 1:
            nxt_d = math.hypot(*(b[i + 1] - keep[-1]))
            if nxt_d < overlap * (rk[-1] + rho[i + 1]) and nxt_d <= max_spacing or \
                    math.hypot(*(b[i] - keep[-1])) < min_spacing:
                changed = True                   # its neighbours overlap without it: redundant
                i += 1
                continue
            keep.append(b[i])
            rk.append(rho[i])
            i += 1
        keep.append(b[-1])
        rk.append(rho[-1])
        out = [keep[0]]
        for j in range(1, len(keep)):
            gap = math.hypot(*(keep[j] - out[-1]))
            need = max(overlap * (rk[j - 1] + rk[j]), min_spacing)
            limit = min(need, max_spacing)
            if gap > limit:
                parts = int(math.ceil(gap / max(limit, 1e-3)))
                for m in range(1, parts):
                    out.append(out[-1] + (keep[j] - out[-1]) / (parts - m + 1))
                changed = True
            out.append(keep[j])
        self.xy = np.array(out)
        return changed

    def point_at(self, s: float) -> np.ndarray:
        seg = np.hypot(*np.diff(self.xy, axis=0).T)
        cum = np.concatenate(([0.0], np.cumsum(seg)))
        if s >= cum[-1]:
            return self.xy[-1].copy()
        k = int(np.searchsorted(cum, s, side="right")) - 1
        t = (s - cum[k]) / max(seg[k], 1e-9)
        return self.xy[k] + t * (self.xy[k + 1] - self.xy[k])


class EBandCore(PathFollower):
    """Elastic band with the controller interface (module ``EBAND``)."""

    MODULE = Module.EBAND
    section = "eband"

    def _reset_method(self) -> None:
        self.band: Band | None = None
        self._end_s = 0.0            # arc length along the plan of the band's last bubble
        self._broken_since: float | None = None
        self._last_replan = -math.inf
        self.replans = 0

    def relax(self, band: Band, tree: cKDTree | None) -> np.ndarray:
        """``iterations`` force updates and bubble maintenance; returns the final radii."""
        p, r = self.p, self.robot.radius
        h = p.grad_step
        for _ in range(p.iterations):
            rho = bubble_radius(tree, band.xy, r, p.rho_max)
            gx = (bubble_radius(tree, band.xy + [h, 0.0], r, p.rho_max)
                  - bubble_radius(tree, band.xy - [h, 0.0], r, p.rho_max)) / (2 * h)
            gy = (bubble_radius(tree, band.xy + [0.0, h], r, p.rho_max)
                  - bubble_radius(tree, band.xy - [0.0, h], r, p.rho_max)) / (2 * h)
            f = band.forces(rho, np.column_stack((gx, gy)), p.k_c, p.k_r, p.rho_0)
            band.xy = band.xy + p.step * np.maximum(rho, p.rho_min)[:, None] * f
            band.maintain(bubble_radius(tree, band.xy, r, p.rho_max), p.overlap, p.min_spacing, p.max_spacing)
        for _ in range(3):          # inserted bubbles get their own radii: repeat until nothing changes
            rho = bubble_radius(tree, band.xy, r, p.rho_max)
            if not band.maintain(rho, p.overlap, p.min_spacing, p.max_spacing):
                break
        return bubble_radius(tree, band.xy, r, p.rho_max)

    def _update_band(self, pose, tracker, s: float) -> Band:
        """The band from the robot to ``band_length`` along the plan: the kept bubbles ahead of the robot,
        then the plan's stretch beyond the old end."""
        p = self.p
        robot = np.array(pose[:2])
        end_s = min(s + p.band_length, tracker.length)
        if self.band is None or len(self.band.xy) < 2:
            pts = tracker.between(s, end_s)
        else:
            old = self.band.xy
            ahead = to_frame(old, pose)[:, 0] > 0.0           # bubbles the robot has passed are dropped
            ahead[-1] = True
            first = int(np.argmax(ahead))
            pts = np.vstack((robot, old[first:-1], tracker.between(self._end_s, end_s)))
        self._end_s = end_s
        pts[0] = robot
        band = Band(pts)
        band.maintain(np.full(len(pts), p.max_spacing), p.overlap, p.min_spacing, p.max_spacing)
        return band

    def command(self, stamp, pose, pts, target, tracker, s, front) -> Steer:
        p = self.p
        band = self._update_band(pose, tracker, s)
        tree = cKDTree(from_frame(pts, pose)) if len(pts) else None
        rho = self.relax(band, tree)
        self.band, self.last_rho = band, rho
        replanned = self._replan_if_broken(stamp, pose, pts, bool((rho[1:] <= 0.0).any()))
        aim = to_frame(self._aim(band, tree, np.array(pose[:2]))[None, :], pose)[0]
        cmd = drive_to(aim, front, nearest_clearance(pts, self.robot.radius), self.b, self.robot)
        reason = (f"v {cmd.linear:.2f} w {cmd.angular:+.2f}: band of {len(band.xy)} bubbles, "
                  f"{band.length:.1f} m, least rho {float(rho.min()):.2f} m" + ("; replanned" if replanned else ""))
        return Steer(cmd.linear, cmd.angular, reason, path=to_frame(band.xy, pose).astype(np.float32))

    def _aim(self, band: Band, tree: cKDTree | None, robot: np.ndarray) -> np.ndarray:
        """The band point ``lookahead`` along it, pulled back (in 5 cm steps) until the straight chord
        from the robot to it keeps ``robot.radius + behavior.min_margin`` from every point."""
        s = self.p.lookahead
        if tree is None:
            return band.point_at(s)
        clear = self.robot.radius + self.b.min_margin
        here = float(tree.query(robot)[0])
        while s > 0.1:
            aim = band.point_at(s)
            n = max(2, int(math.ceil(np.hypot(*(aim - robot)) / 0.05)) + 1)
            chord = robot + np.linspace(0.0, 1.0, n)[1:, None] * (aim - robot)
            if float(tree.query(chord)[0].min()) >= min(clear, here):
                return aim
            s -= 0.05
        return band.point_at(0.1)

    def _replan_if_broken(self, stamp: float, pose, pts: np.ndarray, broken: bool) -> bool:
        """Ask the planner for a new path when the band has been in collision for ``broken_time``."""
        p = self.p
        if not broken:
            self._broken_since = None
            return False
        if self._broken_since is None:
            self._broken_since = stamp
        if (self.replanner is None or stamp - self._broken_since < p.broken_time
                or stamp - self._last_replan < p.replan_period):
            return False
        self._last_replan = stamp
        near = pts[np.hypot(pts[:, 0], pts[:, 1]) <= p.register_range]
        try:
            path = self.replanner(pose, from_frame(near, pose).astype(np.float32))
        except Exception:            # a timeout or a broken planner: keep the band, retry later
            return False
        if path is None or len(path) == 0:
            return False
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] < 2 or not np.isfinite(path).all():
            return False
        self._plan = PlanTracker(path)
        self.band = None
        self._broken_since = None
        self.replans += 1
        return True

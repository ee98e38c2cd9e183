"""What the related-method baselines (VFF, VFH+, elastic band) share: the goal, the global plan and its
lookahead target, the stop cases (no goal, failed, reached), and the :class:`Decision` they return.

Each method is a subclass that only says how the local map and the target become (v, w)
(:meth:`PathFollower.command`). Like the DWA baseline they get the same local map, the same robot
limits and the same global plan as the paper's selector. VFF and VFH+ never ask the planner for a
detour (unlike DWA): they are published as local methods, so a U-trap the planner does not know tests
the method itself (the paper's claim about them), not our planner. The elastic band asks for one only
when its band cannot be deformed out of collision (Quinlan and Khatib's own rule; ``eband.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navlib.geometry import to_frame
from schemas import Module, NavState
from services.runtime.config import NavConfig

from .core import Decision, Replanner
from .modules.common import finite_points, front_distance, strip_width, warm_up
from .modules.gtm import GoalHolder, PlanTracker

NO_GAPS = np.empty((0, 3), np.float32)


@dataclass
class Steer:
    """One method's answer for a cycle."""

    linear: float
    angular: float
    reason: str
    path: np.ndarray | None = None      # what the method plans to drive (base frame), e.g. the band


class PathFollower(GoalHolder):
    """A local method following the lookahead point of the global plan (module ``MODULE``).

    Subclasses set ``MODULE`` and ``section`` (their part of the configuration, with ``lookahead`` and
    ``points_range``), and define :meth:`command` and :meth:`_reset_method`."""

    MODULE: Module = Module.IDLE
    section: str = ""

    def __init__(self, cfg: NavConfig, replanner: Replanner | None = None):
        self.cfg = cfg
        self.robot = cfg.robot
        self.b = cfg.behavior
        self.p = getattr(cfg, self.section)
        self.replanner = replanner          # used by the elastic band only (a broken band)
        warm_up()                           # the shared kernels (front distance, plan projection)
        self.clear_goal()

    def _reset_navigation(self) -> None:
        self.module = Module.IDLE
        self.command_vw = (0.0, 0.0)        # the last (v, w) sent
        self._succeeded = False
        self._line: PlanTracker | None = None
        self._reset_method()

    def _reset_method(self) -> None:
        """Forget the method's own state (new goal, cleared goal)."""

    def command(self, stamp: float, pose: tuple[float, float, float], pts: np.ndarray,
                target: np.ndarray, tracker: PlanTracker, s: float, front: float) -> Steer:
        """(v, w) from the local map ``pts`` (base frame, within ``points_range``) toward ``target`` (the
        plan's lookahead point, base frame); ``tracker``/``s``: the plan and the robot's arc length on it."""
        raise NotImplementedError

    def step(self, stamp: float, pose: tuple[float, float, float], points: np.ndarray,
             resolution: float, velocity: tuple[float, float] | None = None) -> Decision:
        """One decision; ``resolution`` is part of the controller contract, unused by these methods.
        ``velocity`` (the base's measured speeds) too: these methods command as if the base obeyed at once."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        pts = finite_points(points)
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= self.p.points_range]
        previous = self.module
        front = front_distance(pts, strip_width(self.b, self.robot), self.robot.radius, self.b.front_trigger)
        if self.goal is None:
            return self._stop(previous, "no goal", front, NavState.IDLE)
        if self.failed:
            return self._stop(previous, self.failed, front, NavState.FAILED)
        arrived = self.arrival(pose)
        if arrived is not None:
            return self._stop(previous, arrived[1], front, arrived[0], arrived[2])
        self.module = self.MODULE
        tracker = self._tracker(pose)
        s, offset = tracker.project(pose[:2])
        left = tracker.length - s + offset
        target_map = tracker.point_at(s + self.p.lookahead) if left > self.p.lookahead else np.array(self.goal[:2])
        target = to_frame(np.asarray(target_map, dtype=np.float64)[None, :], pose)[0]
        out = self.command(stamp, pose, pts, target, tracker, s, front)
        r = self.robot
        v = min(max(float(out.linear), r.min_linear), r.max_linear)
        w = min(max(float(out.angular), -r.max_angular), r.max_angular)
        self.command_vw = (v, w)
        return Decision(v, w, self.MODULE, previous, "", out.reason, (float(target[0]), float(target[1])),
                        NO_GAPS, front, NavState.ACTIVE, max(0.0, left), path=out.path)

    def _stop(self, previous: Module, reason: str, front: float, nav: NavState, left: float = 0.0) -> Decision:
        self.module = Module.IDLE
        self.command_vw = (0.0, 0.0)
        return Decision(0.0, 0.0, Module.IDLE, previous, "", reason, None, NO_GAPS, front, nav, left)

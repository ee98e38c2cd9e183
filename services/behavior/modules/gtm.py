"""GTM, the Goal Tracking Module: follow the global path while nothing blocks it.

The global path is the planner's ``plan`` (or, without one, the straight line to the goal). GTM aims at
the point ``lookahead`` metres along the path beyond the robot's projection on it. The path is *blocked*
when a local-map point lies closer than the minimum clearance (robot radius + ``min_margin``) to what
the robot is about to drive: the chord from the robot to the lookahead point, then the path on to
``front_trigger`` metres ahead. That is our reading of the paper's "no obstacle is on the robot's path"
and of the 2 m trigger of FSTM (event E1).

Ours: the robot steers at the lookahead point only if the chord to it keeps every point as far as the
path there does (or the preferred clearance, if less); else at the farthest point before it whose chord
does (``common.pursuit_point``): a door approached at an angle, the chord cuts the jamb the path rounds.

Ours: a blocked path that a shift across it by up to ``path_shift`` clears is not blocked; GTM then aims
at the shifted target. The plan lives in the map frame, the points in the robot's, and the localizer's
error (a few centimetres) moves what the robot sees against the plan: in a 0.6 m door with 3 cm to spare
on each side, 5 cm of pose error made the plan clip a jamb the robot clears (MRPB office01add_2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navlib.geometry import to_frame
from schemas import NavState
from services.runtime.config import BehaviorConfig, RobotConfig

from . import kernels
from .common import EPS, clearances, pursuit_point

#: how far along the path (m) the progress search looks beyond the last projection, and before it
SEARCH_AHEAD, SEARCH_BACK = 4.0, 0.5
#: offsets tried each side up to behavior.path_shift (1 cm apart at 0.05 m), and the arc length (m) over
#: which the path's direction at the robot is taken
PATH_SHIFT_STEPS, PATH_SHIFT_TANGENT = 5, 0.1


class PlanTracker:
    """A global path (map frame) and the robot's progress along it (monotone, so a path that doubles
    back on itself is followed in order)."""

    def __init__(self, poses: np.ndarray):
        xy = np.asarray(poses, dtype=np.float64)[:, :2]
        if len(xy) == 0:
            raise ValueError("plan tracker: empty path")
        keep = np.ones(len(xy), bool)
        keep[1:] = np.hypot(*np.diff(xy, axis=0).T) > EPS          # drop repeated poses
        self.xy = xy[keep]
        seg = np.hypot(*np.diff(self.xy, axis=0).T) if len(self.xy) > 1 else np.zeros(0)
        self.s = np.concatenate(([0.0], np.cumsum(seg)))            # arc length at each vertex
        self.length = float(self.s[-1])
        self.progress: float | None = None                          # arc length of the last projection

    def project(self, xy: tuple[float, float]) -> tuple[float, float]:
        """(arc length, distance) of the robot's projection on the path, searched near the last one
        (``SEARCH_BACK`` before to ``SEARCH_AHEAD`` beyond; the whole path the first time); updates the
        progress, which never decreases. Compiled: ``kernels.project_on``."""
        if len(self.xy) == 1:
            return 0.0, float(math.hypot(xy[0] - self.xy[0, 0], xy[1] - self.xy[0, 1]))
        if self.progress is None:
            lo, hi = 0, len(self.xy) - 1
        else:
            lo = max(0, int(np.searchsorted(self.s, self.progress - SEARCH_BACK)) - 1)
            hi = min(len(self.xy) - 1, int(np.searchsorted(self.s, self.progress + SEARCH_AHEAD)) + 1)
        k, tk, l2k, dk = kernels.project_on(self.xy, lo, hi, float(xy[0]), float(xy[1]))
        s = float(self.s[lo + k] + tk * math.sqrt(l2k))
        self.progress = s if self.progress is None else max(self.progress, s)
        return s, float(dk)

    def point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        k = min(int(np.searchsorted(self.s, s, side="right")) - 1, len(self.xy) - 2)
        if k < 0:
            return self.xy[0].copy()
        seg = self.s[k + 1] - self.s[k]
        t = 0.0 if seg <= EPS else (s - self.s[k]) / seg
        return self.xy[k] + t * (self.xy[k + 1] - self.xy[k])

    def between(self, s0: float, s1: float) -> np.ndarray:
        """The path from arc length s0 to s1 (interpolated ends) as M x 2, map frame."""
        s0, s1 = min(max(s0, 0.0), self.length), min(max(s1, 0.0), self.length)
        return np.vstack((self.point_at(s0), self.inner(s0, s1), self.point_at(s1)))

    def inner(self, s0: float, s1: float) -> np.ndarray:
        """The vertices strictly between arc lengths s0 and s1 (K x 2, map frame; ``s`` increases)."""
        return self.xy[int(np.searchsorted(self.s, s0, side="right")):int(np.searchsorted(self.s, s1, side="left"))]


@dataclass
class GtmResult:
    target: np.ndarray          # the point steered at (the lookahead point or short of it), base frame
    goal_direction: float       # bearing (base) of the path point front_trigger ahead: FSTM's theta_g
    check_path: np.ndarray      # what the robot is about to drive, base frame (M x 2), starts at (0, 0)
    blocked: bool               # a point is closer than the minimum clearance to check_path
    blocked_at: float           # distance from the robot to the nearest blocking point (inf if none)
    distance_left: float        # m along the path from the robot's projection to its end (+ offset)
    shift: float = 0.0          # m the check path and target were moved across the path to clear (path_shift)


class GoalHolder:
    """The goal and global path a controller works on, the part every controller shares (the paper's
    selector and the DWA baseline). Subclasses define ``_reset_navigation`` for their own state."""

    goal: tuple[float, float, float] | None
    _plan: PlanTracker | None
    _line: PlanTracker | None

    failed: str = ""            # why the goal failed ("" while it has not): the step reports FAILED with it
    _planned: bool = False      # the planner has delivered a path for this goal
    _succeeded: bool = False    # the goal was declared reached (it stays so until a new goal)
    #: set by the shell from the localizer's status: while it is lost the pose may be metres off, and an
    #: arrival the pose shows is not declared (``arrival``)
    localization_lost: bool = False

    def set_goal(self, goal_xy_yaw: tuple[float, float, float], tolerance: float, goal_id: str) -> None:
        self.goal = tuple(float(v) for v in goal_xy_yaw)
        self.tolerance = float(tolerance)
        self.goal_id = goal_id
        self._plan = None
        self._line = None
        self.failed = ""
        self._planned = False
        self._reset_navigation()

    def arrival(self, pose: tuple[float, float, float]) -> tuple[NavState, str, float] | None:
        """(SUCCEEDED, why, 0) once the pose is within tolerance of the goal, and from then on until a new
        goal; None while it is not. Within tolerance with the localizer lost: (WAITING, why, distance): the
        pose is not to be trusted and, claimed now, the arrival may be metres from the goal, so the robot
        stands and keeps the goal, decided again when the localizer is back (its own recovery, or a pose
        given by `zenav pose`)."""
        assert self.goal is not None
        to_goal = math.hypot(self.goal[0] - pose[0], self.goal[1] - pose[1])
        if not (self._succeeded or to_goal <= self.tolerance):
            return None
        if not self._succeeded and self.localization_lost:
            return NavState.WAITING, (f"at goal {self.goal_id!r} by the pose ({to_goal:.2f} m): arrival not "
                                      "confirmed until localization is back"), to_goal
        self._succeeded = True
        return NavState.SUCCEEDED, f"goal {self.goal_id!r} reached ({to_goal:.2f} m <= {self.tolerance:.2f} m)", 0.0

    @property
    def planned(self) -> bool:
        """The planner has delivered a path (or an empty one) for the current goal."""
        return self._planned

    def plan_failed(self, goal_id: str, message: str) -> bool:
        """The planner could not plan to the goal. Before any path for it arrived, the goal fails with the
        planner's ``message`` (returns True); after one, it is PRM's business (a replan) and is ignored."""
        if self.goal is None or goal_id != self.goal_id or self._planned or self.failed:
            return False
        self.fail(f"planner: {message}")
        return True

    def fail(self, reason: str) -> None:
        """End the current goal as FAILED with ``reason``; the step stops the robot and reports it."""
        self.failed = reason

    def set_plan(self, poses: np.ndarray, goal_id: str) -> bool:
        """Install the planner's path for the current goal; returns False (and ignores it) for a stale
        goal id. An empty path means "no plan": the straight line to the goal is tracked instead."""
        if self.goal is None or goal_id != self.goal_id:
            return False
        poses = np.asarray(poses, dtype=np.float64)
        self._plan = PlanTracker(poses) if len(poses) else None
        self._planned = True
        return True

    def clear_goal(self) -> None:
        self.failed = ""
        self._planned = False
        self.goal = None
        self.tolerance = 0.0
        self.goal_id = ""
        self._plan = None
        self._line = None
        self._reset_navigation()

    def _tracker(self, pose: tuple[float, float, float]) -> PlanTracker:
        """The global path to follow: the plan, or without one the straight line from where the robot
        was when it first needed one to the goal."""
        if self._plan is not None:
            return self._plan
        if self._line is None:
            self._line = PlanTracker(np.array([[pose[0], pose[1]], [self.goal[0], self.goal[1]]]))
        return self._line

    def _reset_navigation(self) -> None:
        raise NotImplementedError


def _point_to_base(xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """One map-frame point -> the base frame: :func:`navlib.geometry.to_frame`'s arithmetic without its
    array overhead."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = float(xy[0]) - pose[0], float(xy[1]) - pose[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def _c_array(points: np.ndarray) -> np.ndarray:
    """The points as the compiled kernels take them (C-contiguous, writable float64; a no-op for the
    core's own arrays), so numba never meets a new argument type in a cycle."""
    out = np.ascontiguousarray(points, dtype=np.float64)
    return out if out.flags.writeable else out.copy()


def goal_tracking(tracker: PlanTracker, pose: tuple[float, float, float], points: np.ndarray,
                  cfg: BehaviorConfig, robot: RobotConfig, horizon: float | None = None) -> GtmResult:
    """GTM's target and path check; ``horizon`` (m, default ``front_trigger``) is how far along the path
    and from the robot the check reaches (longer while FSTM steps aside: ``behavior.fstm_release``)."""
    horizon = cfg.front_trigger if horizon is None else horizon
    s, offset = tracker.project((pose[0], pose[1]))
    far = min(s + horizon, tracker.length)
    ahead = min(s + cfg.lookahead, tracker.length)
    target = _point_to_base(tracker.point_at(ahead), pose)
    far_pt = _point_to_base(tracker.point_at(far), pose)
    goal_pt = far_pt if horizon == cfg.front_trigger else \
        _point_to_base(tracker.point_at(min(s + cfg.front_trigger, tracker.length)), pose)
    # the robot, the chord to the lookahead point, then the path on to the horizon: the rows of
    # vstack(([0, 0], target, to_frame(tracker.between(ahead, far)))), whose first and last rows are
    # target and far_pt again (the same arithmetic), built without recomputing them
    rows = [(0.0, 0.0), target]
    if far > ahead + EPS:
        rows.append(target)
        inner = tracker.inner(ahead, far)
        if len(inner):
            rows.extend(to_frame(inner, pose))
        rows.append(far_pt)
    check = np.array(rows)
    preferred, minimum = clearances(cfg, robot)
    # the nearest point closer than the minimum clearance to the check path (a point already closer than
    # that to the robot only counts if the path brings the robot nearer to it), among
    # those within the horizon (+ the clearance) of the robot; compiled (kernels.blocked_at)
    pts = _c_array(points)
    blocked_at = kernels.blocked_at(pts, check, float(minimum), float(horizon)) if len(points) else math.inf
    shift = 0.0
    if blocked_at < math.inf and cfg.path_shift > 0.0:
        check, shift = _shifted_clear(tracker, s, pose, pts, check, float(minimum), float(horizon), cfg)
        if shift != 0.0:
            target, blocked_at = check[1].copy(), math.inf
    if shift == 0.0 and len(points):
        # steer at the lookahead point only where the chord to it keeps the plan's clearance (a door
        # approached at an angle: the chord cuts the jamb the plan rounds); the plan from the robot is
        # the rows of vstack(([0, 0], to_frame(tracker.between(s, ahead)))), built from what is at hand
        lead = [(0.0, 0.0), _point_to_base(tracker.point_at(s), pose)]
        inner = tracker.inner(s, ahead)
        if len(inner):
            lead.extend(to_frame(inner, pose))
        lead.append(target)
        target = pursuit_point(np.array(lead), pts, preferred)
    return GtmResult(target=target, goal_direction=math.atan2(goal_pt[1], goal_pt[0]), check_path=check,
                     blocked=blocked_at < math.inf, blocked_at=blocked_at,
                     distance_left=tracker.length - s + offset, shift=shift)


def _shifted_clear(tracker: PlanTracker, s: float, pose: tuple[float, float, float], points: np.ndarray,
                   check: np.ndarray, minimum: float, horizon: float, cfg: BehaviorConfig
                   ) -> tuple[np.ndarray, float]:
    """The check path moved across the path (its normal at the robot's projection), the robot's own end
    kept, by the least of ``path_shift`` / ``PATH_SHIFT_STEPS`` steps up to ``path_shift`` either way that
    clears it, and that offset (m, + to the left); (check, 0.0) when none does. The plan is in the map
    frame and the points in the robot's: a pose some centimetres off moves a door the path runs through
    by as much against it, and the path then clips a jamb it clears."""
    # a shift of o moves the path by |o|: a point closer than minimum - path_shift blocks every one
    if kernels.blocked_at(points, check, minimum - cfg.path_shift, horizon) < math.inf:
        return check, 0.0
    a, b = tracker.point_at(s), tracker.point_at(s + PATH_SHIFT_TANGENT)
    d = b - a
    norm = float(math.hypot(d[0], d[1]))
    if norm < EPS:
        return check, 0.0
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    tx, ty = (c * d[0] + sn * d[1]) / norm, (-sn * d[0] + c * d[1]) / norm     # the tangent, base frame
    normal = np.array([-ty, tx])
    for k in range(1, PATH_SHIFT_STEPS + 1):
        for sign in (1.0, -1.0):
            o = sign * cfg.path_shift * k / PATH_SHIFT_STEPS
            moved = check.copy()
            moved[1:] += o * normal
            if kernels.blocked_at(points, moved, minimum, horizon) == math.inf:
                return moved, o
    return check, 0.0

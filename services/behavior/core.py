"""The behavior selector of Kang et al. (2008), Fig. 2, as a pure core (numpy; no Zenoh, no clock).

Each cycle :meth:`BehaviorCore.step` gets the local map (base frame), the robot's map pose at the map's
stamp, and decides which of the five modules drives, returning a :class:`Decision` with (v, w).

Transitions of Fig. 2, as we number them (an event is named after the module it enters):

=====  ============================  ===============================================================
event  enters                        when
=====  ============================  ===============================================================
E1     FSTM  (from GTM, CFM, WM)     a point is on the path closer than ``front_trigger`` (2 m) and a
                                     feasible gap exists in front; from CFM: the passage ended; from
                                     WM: a gap opened
E2     CFM   (from FSTM)             FSTM is steering and lateral obstacles on both sides come within
                                     ``cfm_threshold`` in a passage narrower than ``cfm_passage``
E3     PRM   (from GTM, FSTM, CFM,   no feasible gap in front: the front obstacles are registered with
       WM)                           the planner and its detour followed; from WM: a retry found one
E4     WM    (from PRM)              the planner found no detour
E5     GTM   (from any)              the global path is clear again
=====  ============================  ===============================================================

Hysteresis: a module wanted by the checks must be wanted ``hysteresis_cycles`` cycles in a row before
the selector switches to it, so noise in one scan does not make it chatter. Two switches are results,
not measurements, and happen at once: PRM -> WM when the planner finds nothing, WM -> PRM when a retry
finds a path. Leaving IDLE (a new goal) is immediate too. While a switch is pending the current module
keeps driving if it still has a target; if it has none (FSTM without a feasible gap) the robot stops.

Timing uses only the ``stamp`` of each step (WM's retry period, PRM's replan period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from schemas import Module, NavState
from services.runtime.config import NavConfig

from .modules import kernels
from .modules.cfm import CfmResult, contour_following
from .modules.common import STOP, Command, drive_to, wrap
from .modules.fstm import FstmResult, free_space_tracking
from .modules.gtm import GoalHolder, GtmResult, PlanTracker, goal_tracking
from .modules.prm import Replanner, request_detour
from .modules.wm import WaitState

__all__ = ["BehaviorCore", "Decision", "Replanner", "EVENT_FOR_MODULE"]

#: the event of Fig. 2 that enters each module (see the table above)
EVENT_FOR_MODULE = {Module.FSTM: "E1", Module.CFM: "E2", Module.PRM: "E3", Module.WM: "E4", Module.GTM: "E5"}


@dataclass
class Decision:
    linear: float                           # m/s, within the robot's limits
    angular: float                          # rad/s, within the robot's limits
    module: Module                          # active module after this cycle
    previous: Module                        # active module before this cycle
    event: str                              # "E1".."E5" when the module changed this cycle, else ""
    reason: str                             # human-readable why
    subgoal: tuple[float, float] | None     # the active module's target, base frame
    gaps: np.ndarray                        # float32 K x 3 (x, y, theta) FSTM's candidate gaps, base frame
    front_distance: float                   # m the robot can drive straight ahead before touching a point
    nav_state: NavState
    distance_left: float                    # m along the plan (or straight line) to the goal
    path: np.ndarray | None = field(default=None, repr=False)   # FSTM's adjusted path, base frame


_NO_GAPS = np.empty((0, 3), np.float32)


class BehaviorCore(GoalHolder):
    #: the routines of the cycle that do the geometry; ``bench/bench_cores.py`` times a subclass with the
    #: plain reference path adjustment (``modules/reference.py``) beside this one
    goal_tracking = staticmethod(goal_tracking)
    free_space_tracking = staticmethod(free_space_tracking)

    def __init__(self, cfg: NavConfig, replanner: Replanner | None = None):
        self.cfg = cfg
        self.b = cfg.behavior
        self.robot = cfg.robot
        self.replanner = replanner
        self.front_horizon = max(self.b.gap_range, self.b.front_trigger, self.b.slow_distance)
        kernels.warm_up()          # compile (or load) the numba kernels now, not in the first cycle
        self.clear_goal()

    # --- inputs ----------------------------------------------------------------------------------------
    def _reset_navigation(self) -> None:
        self.module = Module.IDLE
        self._pending: Module | None = None
        self._pending_count = 0
        self._theta_prev_map: float | None = None     # FSTM's theta_{t-1}, map frame (survives turning)
        self._succeeded = False
        self._replan_failed = False
        self._last_replan = -math.inf
        self._wait: WaitState | None = None
        self._replan_reason = ""

    @property
    def pending(self) -> tuple[Module | None, int]:
        """The module the selector is counting toward and for how many cycles."""
        return self._pending, self._pending_count

    # --- the cycle -------------------------------------------------------------------------------------
    def step(self, stamp: float, pose: tuple[float, float, float], points: np.ndarray) -> Decision:
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        pts = kernels.finite_rows(pts if pts.flags.writeable else pts.copy())   # a new C array, finite rows
        previous = self.module
        half = self.b.front_width / 2.0            # common.front_distance, compiled
        front = float(kernels.front_distance(pts, half, max(0.0, self.robot.radius - half), float(self.front_horizon)))

        if self.goal is None:
            self.module = Module.IDLE
            return Decision(0.0, 0.0, Module.IDLE, previous, "", "no goal", None, _NO_GAPS, front,
                            NavState.IDLE, 0.0)
        to_goal = math.hypot(self.goal[0] - pose[0], self.goal[1] - pose[1])
        if self._succeeded or to_goal <= self.tolerance:
            self._succeeded = True
            self.module = Module.IDLE
            return Decision(0.0, 0.0, Module.IDLE, previous, "", f"goal {self.goal_id!r} reached "
                            f"({to_goal:.2f} m <= {self.tolerance:.2f} m)", None, _NO_GAPS, front,
                            NavState.SUCCEEDED, 0.0)

        # what the checks want this cycle
        gtm = self.goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot)
        fstm: FstmResult | None = None
        cfm: CfmResult | None = None
        if gtm.blocked or self.module in (Module.FSTM, Module.CFM):
            fstm = self.free_space_tracking(pts, gtm.goal_direction, self._theta_prev(pose), self.b, self.robot,
                                            self.cfg.local_map.resolution)
            if fstm.feasible:
                cfm = contour_following(pts, fstm.subgoal, self.b, self.robot)
        if not gtm.blocked:
            wanted, why = Module.GTM, "global path clear"
        elif fstm is not None and fstm.feasible:
            if cfm is not None:
                wanted, why = Module.CFM, (f"narrow passage {cfm.width:.2f} m: lateral points within "
                                           f"{self.b.cfm_threshold:.2f} m")
            else:
                wanted, why = Module.FSTM, (f"obstacle on the path {gtm.blocked_at:.2f} m away; gap at "
                                            f"{math.degrees(fstm.theta):+.0f} deg (cost "
                                            f"{fstm.costs[fstm.chosen]:.2f}, {fstm.bends} bends)")
        else:
            n = 0 if fstm is None else len(fstm.gaps)
            wanted, why = Module.PRM, (f"obstacle on the path {gtm.blocked_at:.2f} m away and no feasible "
                                       f"gap in front ({n} candidates)")
            if fstm is not None and fstm.rejected:
                why += ": " + "; ".join(fstm.rejected[:2])
        if wanted == Module.CFM and self.module not in (Module.FSTM, Module.CFM):
            wanted = Module.FSTM                            # CFM refines FSTM (E2): enter through FSTM first

        # the selector with hysteresis
        event = ""
        reason = why
        if self.module == Module.PRM and self._replan_failed:
            self._switch(Module.WM, stamp)
            event, reason = "E4", self._replan_reason
        elif self.module == Module.WM and wanted == Module.PRM:
            self._pending, self._pending_count = None, 0
            if self._wait is not None and self._wait.retry_due(stamp, self.b):
                if self._replan(stamp, pose, pts):
                    self._switch(Module.PRM, stamp)
                    event, reason = "E3", "waiting: " + self._replan_reason
                    gtm = self.goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot)
                else:
                    reason = f"waiting {self._wait.waited(stamp):.1f} s: " + self._replan_reason
            else:
                reason = f"waiting {self._wait.waited(stamp) if self._wait else 0.0:.1f} s: no gap, no detour"
        elif wanted == self.module:
            self._pending, self._pending_count = None, 0
            if wanted == Module.PRM and stamp - self._last_replan >= self.b.wait_retry:
                if self._replan(stamp, pose, pts):
                    reason = "replanned: " + self._replan_reason
                    gtm = self.goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot)
                else:
                    reason = self._replan_reason
        else:
            if wanted == self._pending:
                self._pending_count += 1
            else:
                self._pending, self._pending_count = wanted, 1
            if self.module == Module.IDLE or self._pending_count >= self.b.hysteresis_cycles:
                self._switch(wanted, stamp)
                event = EVENT_FOR_MODULE[wanted]
                if wanted == Module.PRM:
                    ok = self._replan(stamp, pose, pts)
                    reason = why + ("; " + self._replan_reason)
                    if ok:
                        gtm = self.goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot)
            else:
                reason = f"{self.module.value} until {wanted.value} is wanted {self.b.hysteresis_cycles} " \
                         f"cycles ({self._pending_count} so far): {why}"

        # the active module's command
        command, subgoal = self._command(gtm, fstm, cfm, front)
        if self.module in (Module.FSTM, Module.CFM) and fstm is not None and fstm.theta is not None:
            self._theta_prev_map = wrap(fstm.theta + pose[2])
        elif self.module == Module.GTM:
            self._theta_prev_map = None
        nav = NavState.WAITING if self.module == Module.WM else NavState.ACTIVE
        gaps = fstm.gaps.astype(np.float32) if fstm is not None and len(fstm.gaps) else _NO_GAPS
        return Decision(command.linear, command.angular, self.module, previous, event, reason,
                        None if subgoal is None else (float(subgoal[0]), float(subgoal[1])), gaps, front,
                        nav, max(0.0, gtm.distance_left),
                        path=fstm.path if fstm is not None and self.module in (Module.FSTM, Module.CFM) else None)

    # --- helpers ---------------------------------------------------------------------------------------
    def _theta_prev(self, pose: tuple[float, float, float]) -> float | None:
        return None if self._theta_prev_map is None else wrap(self._theta_prev_map - pose[2])

    def _switch(self, module: Module, stamp: float) -> None:
        self.module = module
        self._pending, self._pending_count = None, 0
        if module == Module.WM:
            self._wait = WaitState(since=stamp, last_try=self._last_replan)
        else:
            self._wait = None
        if module != Module.PRM:
            self._replan_failed = False

    def _replan(self, stamp: float, pose: tuple[float, float, float], pts: np.ndarray) -> bool:
        path, self._replan_reason = request_detour(self.replanner, pose, pts, self.b)
        self._last_replan = stamp
        if self._wait is not None:
            self._wait.last_try = stamp
        if path is None:
            self._replan_failed = self.module == Module.PRM
            return False
        self._plan = PlanTracker(path)
        self._replan_failed = False
        return True

    def _command(self, gtm: GtmResult, fstm: FstmResult | None, cfm: CfmResult | None, front: float
                 ) -> tuple[Command, np.ndarray | None]:
        m = self.module
        target: np.ndarray | None = None
        if m in (Module.GTM, Module.PRM) and not (m == Module.PRM and self._replan_failed):
            target = gtm.target
        elif m == Module.CFM:
            target = cfm.target if cfm is not None else (fstm.subgoal if fstm is not None else None)
        elif m == Module.FSTM and fstm is not None:
            target = fstm.subgoal
        if target is None:
            return STOP, None
        return drive_to(target, front, self.b, self.robot), target

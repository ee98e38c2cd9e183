"""The behavior selector of Kang et al. (2008), Fig. 2, as a pure core (numpy; no Zenoh, no clock).

Each cycle :meth:`BehaviorCore.step` gets the local map (base frame, with its cell size), the robot's map
pose at the map's stamp, and decides which of the five modules drives, returning a :class:`Decision`
with (v, w). A cycle reads: **observe** (GTM's path check, the front distance, FSTM, CFM, the planner's
last answer, the progress monitor) -> **select** (the transition table of ``modules/selector.py``, with
its debounce and oscillation damper) -> **command** (the active module's target through the motion law).

Timing uses only the ``stamp`` of each step (WM's retry period, PRM's replan period, the progress monitor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navlib.geometry import relative
from schemas import Module, NavState
from services.runtime.config import NavConfig

from .modules.cfm import CfmResult, contour_following
from .modules.common import (STOP, Command, backoff_room, escape_turn, evade, finite_points, front_distance,
                             nearest_clearance, safe_turn, steer, strip_width, warm_up, wrap)
from .modules.fstm import FstmResult, free_space_tracking
from .modules.gtm import GoalHolder, GtmResult, PlanTracker, goal_tracking
from .modules.prm import Replanner, request_detour
from .modules.progress import LoopDetector, ProgressMonitor
from .modules.selector import (EVENT_FOR_MODULE, Debounce, Observation, OscillationDamper, check_transition,
                               select)
from .modules.wm import WaitState

__all__ = ["BehaviorCore", "Decision", "Replanner", "EVENT_FOR_MODULE", "RECOVERY_STEPS"]

#: the progress monitor's recovery, one step per stall (issue 11, item 4); a step the robot has no room or
#: no means for (backing up without ``robot.min_linear < 0``) is skipped at once
RECOVERY_STEPS = ("back off", "rotate", "replan", "replan or wait")
BACKOFF_MIN = 0.05     # m of clear room behind below which the robot does not back up (two rear-check poses)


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


NO_GAPS = np.empty((0, 3), np.float32)


class BehaviorCore(GoalHolder):
    def __init__(self, cfg: NavConfig, replanner: Replanner | None = None):
        self.cfg = cfg
        self.b = cfg.behavior
        self.robot = cfg.robot
        self.replanner = replanner
        self.front_horizon = max(self.b.gap_range, self.b.front_trigger, self.b.slow_distance)
        warm_up()                  # compile (or load) the numba kernels now, not in the first cycle
        self._start: tuple[float, float] | None = None    # the base's measured (v, w) this cycle
        self.clear_goal()

    # --- inputs ----------------------------------------------------------------------------------------
    def _reset_navigation(self) -> None:
        self.module = Module.IDLE
        self.debounce = Debounce(self.b.hysteresis_cycles)
        self.damper = OscillationDamper(self.b.oscillation_switches, self.b.oscillation_window,
                                        self.b.oscillation_factor)
        self.progress = ProgressMonitor(self.b.progress_time, self.b.progress_distance)
        self.loops = LoopDetector(self.b.loop_radius, self.b.loop_travel, self.b.progress_distance) \
            if self.b.loop_travel > 0.0 else None     # off by default (docs/behavior.md, "Loops")
        self._recovery = 0                            # recovery steps taken since the last progress
        self._tried: list[str] = []                   # the steps of this stall that were not skipped
        self._backoff_until = -math.inf
        self._stalled_since = -math.inf               # stamp of the last progress before this stall
        self._progress_path: PlanTracker | None = None  # the path the progress monitor measures along
        self._rotate_until = -math.inf
        self._theta_prev_map: float | None = None     # FSTM's theta_{t-1}, map frame (survives turning)
        self._last_path: tuple[np.ndarray, tuple] | None = None   # FSTM's last path, in the base frame of
                                                      #   the pose it was chosen at (and that pose)
        self._succeeded = False
        self._replan_failed = False
        self._aside = False                           # FSTM chose a side on the lateral axis this episode
                                                      #   (set while FSTM drives; any switch clears it)
        self._last_replan = -math.inf
        self._wait: WaitState | None = None
        self._replan_reason = ""

    @property
    def pending(self) -> tuple[Module | None, int]:
        """The module the selector is counting toward and for how many cycles."""
        return self.debounce.pending, self.debounce.count

    # --- the cycle -------------------------------------------------------------------------------------
    def step(self, stamp: float, pose: tuple[float, float, float], points: np.ndarray,
             resolution: float, velocity: tuple[float, float] | None = None) -> Decision:
        """One decision on the local map ``points`` (base frame, N x 2) of cell size ``resolution`` (m).
        ``velocity``: the base's measured (v, w) at ``stamp`` (odometry), if known: a footprint robot's
        turn and arc checks roll out from it at the acceleration limits (``modules/common.py``, steer)."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._start = None if velocity is None else (float(velocity[0]), float(velocity[1]))
        pts = finite_points(points)
        previous = self.module
        front = front_distance(pts, strip_width(self.b, self.robot), self.robot.radius, self.front_horizon)
        done = self._terminal(previous, front, pose)
        if done is not None:
            return done
        gtm, fstm, cfm, obs, why = self._observe(stamp, pose, pts, resolution, front)
        event, reason, gtm = self._select(stamp, pose, pts, obs, why, gtm)
        # FSTM stepping aside onto the lateral axis (out of a trap) holds the longer release horizon until
        # another module takes over (_switch clears it)
        if self.module == Module.FSTM and fstm is not None and fstm.aside:
            self._aside = True
        return self._command(stamp, pose, pts, gtm, fstm, cfm, front, previous, event, reason)

    def _terminal(self, previous: Module, front: float, pose) -> Decision | None:
        """No goal, a failed goal, or the goal reached: stop (None: keep navigating)."""
        if self.goal is None:
            state, reason, left = NavState.IDLE, "no goal", 0.0
        elif self.failed:
            state, reason, left = NavState.FAILED, self.failed, 0.0
        else:
            arrived = self.arrival(pose)
            if arrived is None:
                return None
            state, reason, left = arrived
        self.module, self._aside = Module.IDLE, False
        return Decision(0.0, 0.0, Module.IDLE, previous, "", reason, None, NO_GAPS, front, state, left)

    def _observe(self, stamp, pose, pts, resolution, front):
        """GTM's path check, FSTM and CFM, the progress monitor: the guards' inputs."""
        to_goal = math.hypot(self.goal[0] - pose[0], self.goal[1] - pose[1])
        tracker = self._tracker(pose)
        # while FSTM steps aside out of a trap (a side on its lateral axis), the path must be clear
        # fstm_release farther to hand back to GTM (a hysteresis in distance: else the trap's wall just
        # beyond the trigger ends each step aside and GTM turns the robot back into it)
        horizon = self.b.front_trigger + (self.b.fstm_release if self._aside else 0.0)
        gtm = goal_tracking(tracker, pose, pts, self.b, self.robot, horizon)
        # the paper's trigger, "closer than 2 m from the robot": our reading is from the robot's edge
        near = horizon + self.robot.radius                      # the same, from the robot's centre
        ahead = self.b.trigger_on_front and front < self.b.front_trigger
        triggered = (gtm.blocked and gtm.blocked_at < near) or ahead
        fstm: FstmResult | None = None
        cfm: CfmResult | None = None
        if triggered or self.module in (Module.FSTM, Module.CFM):
            # no side on the lateral axis while waiting: after local_map.memory seconds standing, what the
            # laser does not see has faded and the "edge" there is the field of view's (paper_d_dynamic)
            previous = None if self._last_path is None else (self._last_path[0], relative(pose, self._last_path[1]))
            fstm = free_space_tracking(pts, gtm.goal_direction, self._theta_prev(pose), self.b, self.robot,
                                       resolution, on_axis=self.module != Module.WM, previous=previous)
        release = self.b.cfm_release if self.module == Module.CFM else 0.0    # CFM's hysteresis
        # CFM along FSTM's path (the paper's CFM), reading the robot's station only (an FSTM subgoal round an
        # obstacle would draw it into side passages: BARN train world 181); on a clear path along the plan's
        # way, reading ahead too, while the passage runs where the plan goes (at a door off a corridor the
        # plan turns out of it, and GTM takes the robot through)
        if not triggered and self.b.cfm_on_path:
            cfm = contour_following(pts, gtm.target, self.b, self.robot, release, ahead=True,
                                    max_turn=math.radians(self.b.cfm_path_turn))
        elif fstm is not None and fstm.feasible:
            cfm = contour_following(pts, fstm.subgoal, self.b, self.robot, release, ahead=not triggered)
        detour = False
        if self.module == Module.WM and triggered and not (fstm is not None and fstm.feasible) \
                and self._wait is not None and self._wait.retry_due(stamp, self.b):
            detour = self._replan(stamp, pose, pts)
        stalled = self._progress(stamp, (gtm.distance_left, to_goal), tracker, pts, pose)
        obs = Observation(triggered=triggered, gap=fstm is not None and fstm.feasible, narrow=cfm is not None,
                          replan_failed=self._replan_failed, detour=detour, stalled=stalled)
        return gtm, fstm, cfm, obs, self._why(gtm, fstm, cfm, front, ahead and not gtm.blocked, triggered)

    def _why(self, gtm: GtmResult, fstm: FstmResult | None, cfm: CfmResult | None, front: float, ahead: bool,
             triggered: bool) -> str:
        if not triggered:
            return "global path clear" + (f"; narrow passage {cfm.width:.2f} m: lateral points within "
                                           f"{self.b.cfm_threshold:.2f} m" if cfm is not None else "")
        what = f"obstacle {front:.2f} m in front" if ahead else f"obstacle on the path {gtm.blocked_at:.2f} m away"
        if fstm is not None and fstm.feasible:
            if cfm is not None:
                return f"narrow passage {cfm.width:.2f} m: lateral points within {self.b.cfm_threshold:.2f} m"
            return (f"{what}; gap at {math.degrees(fstm.theta):+.0f} deg (cost {fstm.costs[fstm.chosen]:.2f}, "
                    f"{fstm.bends} bends)")
        n = 0 if fstm is None else len(fstm.gaps)
        why = f"{what} and no feasible gap in front ({n} candidates)"
        if fstm is not None and fstm.rejected:
            why += ": " + "; ".join(fstm.rejected[:2])
        return why

    def _select(self, stamp, pose, pts, obs: Observation, why: str, gtm: GtmResult):
        """Apply the first matching row of the transition table (debounced unless immediate)."""
        row = select(self.module, obs)
        event, reason = "", why
        if row is None or row.dest == self.module:
            self.debounce.reset()
            if self.module == Module.WM:
                waited = self._wait.waited(stamp) if self._wait else 0.0
                reason = f"waiting {waited:.1f} s: {self._replan_reason or 'no gap, no detour'}"
            elif self.module == Module.PRM and stamp - self._last_replan >= self.b.wait_retry:
                ok = self._replan(stamp, pose, pts)            # the replan rate limit: once per wait_retry
                reason = ("replanned: " if ok else "") + self._replan_reason
                gtm = goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot) if ok else gtm
            return event, reason, gtm
        if obs.stalled and row.guard == "stalled":
            reason = f"no progress for {self.b.progress_time:.0f} s (recovery {self._recovery}): {why}"
        elif row.guard == "replan failed" or row.guard == "retry found a detour":
            reason = ("waiting: " if row.dest == Module.PRM else "") + self._replan_reason
        cycles = self.damper.cycles(stamp, self.b.hysteresis_cycles)
        self.debounce.cycles = cycles
        if not (row.immediate or self.debounce.want(row.dest)):
            return "", (f"{self.module.value} until {row.dest.value} is wanted {cycles} cycles "
                        f"({self.debounce.count} so far): {why}"), gtm
        self._switch(row.dest, stamp)
        event = row.event
        if self.damper.record(stamp):
            reason += f"; oscillating: debounce x{self.b.oscillation_factor} for {self.b.oscillation_window:.0f} s"
        if row.dest == Module.PRM and row.guard != "retry found a detour":
            ok = self._replan(stamp, pose, pts)
            reason += "; " + self._replan_reason
        else:
            ok = row.dest == Module.PRM
        if ok:
            gtm = goal_tracking(self._tracker(pose), pose, pts, self.b, self.robot)
        return event, reason, gtm

    def _command(self, stamp, pose, pts, gtm, fstm, cfm, front, previous, event, reason) -> Decision:
        if self.failed:                                # the progress monitor gave up this cycle
            return self._terminal(previous, front, pose)
        target = self._target(gtm, fstm, cfm)
        clearance = nearest_clearance(pts, self.robot.radius)
        turn = self.robot.max_angular * self.b.recovery_turn_rate
        if stamp < self._backoff_until and backoff_room(pts, BACKOFF_MIN, self.b, self.robot) < BACKOFF_MIN:
            self._backoff_until = -math.inf            # something behind now: stop backing up
        rotate = safe_turn(pts, turn, self.b, self.robot, self._start) if stamp < self._rotate_until else 0.0
        if stamp < self._rotate_until and rotate == 0.0:
            self._rotate_until = -math.inf             # a corner would touch a point either way: stop turning
        if stamp < self._backoff_until:                # recovery: back straight up, out of the wedge
            command = Command(-self._backoff_speed(), 0.0)
            reason = f"recovery: backing up ({self._backoff_until - stamp:.1f} s left); " + reason
        elif stamp < self._rotate_until:               # recovery: turn on the spot to look around
            command = Command(0.0, rotate)
            reason = f"recovery: turning on the spot ({self._rotate_until - stamp:.1f} s left); " + reason
        else:
            command = STOP if target is None else steer(target, front, clearance, pts, self.b, self.robot,
                                                        start=self._start)
            # Circles only: a box's front distance is at stop_distance when a point is at its front edge,
            # and turning away from it advances that half of the edge into it (safe_turn refuses the turn).
            # Before the arc check (steer), a box that did turn away arced back and swung a corner into
            # what it escaped (BARN test world 270).
            if target is not None and command.linear == 0.0 and front <= self.b.stop_distance and \
                    self.module != Module.WM and not self.robot.footprint:
                turn = escape_turn(pts, target, self.b, self.robot)
                if turn is not None:                   # a point at the side blocks the way ahead: the law
                    # steers to the freeing heading (v stays 0 at this front distance)
                    command = steer((math.cos(turn), math.sin(turn)), front, clearance, pts, self.b, self.robot)
                    reason = f"blocked at the side: turning {math.degrees(turn):+.0f} deg to clear it; " + reason
            if command.linear == 0.0 and command.angular != 0.0:      # turning on the spot: room for corners?
                w = safe_turn(pts, command.angular, self.b, self.robot, self._start)
                if w == 0.0:
                    command = steer(target, front, clearance, pts, self.b, self.robot, in_place=False,
                                    start=self._start)
                    if command.linear <= 0.0:          # the target is behind: an arc would be a turn too
                        command = STOP
                    reason = ("no room to turn on the spot: " + ("turning on an arc; " if command.linear > 0.0
                                                                  else "stopped; ")) + reason
                elif w != command.angular:
                    reason = ("turning the other way round (room for the corners); " if w * command.angular < 0.0
                              else f"turning at {w:+.2f} rad/s (room to stop the turn); ") + reason
                    command = Command(0.0, w)
            evasive = evade(pts, command, self.b, self.robot, self._start)
            if evasive is not None:                    # too fast to stop short of a point: brake round it
                command = evasive
                reason = f"cannot stop short of a point: braking, turning at {evasive.angular:+.2f} rad/s; " + reason
        if self.module in (Module.FSTM, Module.CFM) and fstm is not None and fstm.theta is not None:
            self._theta_prev_map = wrap(fstm.theta + pose[2])
            self._last_path = (fstm.path, pose)
        elif self.module == Module.GTM:
            self._theta_prev_map, self._last_path = None, None
        nav = NavState.WAITING if self.module == Module.WM else NavState.ACTIVE
        gaps = fstm.gaps.astype(np.float32) if fstm is not None and len(fstm.gaps) else NO_GAPS
        return Decision(command.linear, command.angular, self.module, previous, event, reason,
                        None if target is None else (float(target[0]), float(target[1])), gaps, front,
                        nav, max(0.0, gtm.distance_left),
                        path=fstm.path if fstm is not None and self.module in (Module.FSTM, Module.CFM) else None)

    # --- helpers ---------------------------------------------------------------------------------------
    def _progress(self, stamp: float, left: tuple[float, float], path: PlanTracker, pts: np.ndarray,
                  pose: tuple[float, float, float]) -> bool:
        """The progress monitor's recovery: each ``progress_time`` without ``progress_distance`` of
        progress takes the next step of ``RECOVERY_STEPS`` (back straight up, turn on the spot, replan (PRM),
        replan or wait (WM)); one more fails the goal, naming the steps taken.

        Progress is a gain in either of ``left``: what is left of the global path from the robot's
        projection (plus its offset from it), so a corridor that leads away from the goal first (a maze, a
        loop track) is progress; or the straight line to the goal, so going round obstacles off the path
        (FSTM in a crowd) is too. A new path (a replan, PRM's detour) is measured from where the robot
        stands on it; the clock runs on. A robot that cannot reverse (``robot.min_linear`` 0) or has less
        than ``BACKOFF_MIN`` of room behind skips the back-off; one whose corners would touch a point turning
        either way skips the turn (``safe_turn``); each goes on to the next step at once.

        With ``loop_travel`` > 0 (off by default), going round a loop (``LoopDetector``: back at a place
        after ``loop_travel`` of driving, no closer to the goal in straight line) is a stall too, whatever
        the path's measure says: each new path restarts that measure, so a robot circling a block it cannot
        get through never stalls by it. Each loop takes the next step; while loops are counted, only a
        gain in straight line resets the sequence."""
        if path is not self._progress_path:
            self._progress_path = path
            self.progress.rebase(0, left[0])
        gained = self.progress.update(stamp, left)
        closed = None if self.loops is None else self.loops.update(pose[0], pose[1], self.progress.best[1])
        if closed is not None:
            self.progress.restart(stamp, left)
            return self._recover(stamp, left, pts, closed)
        if gained:
            if self.loops is None or self.loops.loops == 0:
                self._recovery = 0
            return False
        if not self.progress.stalled(stamp):
            return False
        self.progress.restart(stamp, left)
        return self._recover(stamp, left, pts, None)

    def _recover(self, stamp: float, left: tuple[float, float], pts: np.ndarray,
                 loop: tuple[float, float] | None) -> bool:
        """The next step of ``RECOVERY_STEPS`` for a stall (``loop``: where a loop closed, or None); past the
        last, the goal FAILED. True when the step is a replan the selector takes (PRM)."""
        if self._recovery == 0:
            self._stalled_since = stamp - (0.0 if loop is not None else self.b.progress_time)
            self._tried = []
        while True:
            self._recovery += 1
            if self._recovery > len(RECOVERY_STEPS):
                tried = f"recovery tried: {', '.join(self._tried) or 'none'}"
                if loop is not None:
                    self.fail(f"circling: {self.loops.loops} loops in {stamp - self._stalled_since:.0f} s (the last "
                              f"closed at ({loop[0]:.1f}, {loop[1]:.1f})), no closer to the goal than "
                              f"{self.progress.best[1]:.2f} m in straight line ({tried}); {left[0]:.2f} m left")
                else:
                    self.fail(f"no progress toward the goal for {stamp - self._stalled_since:.0f} s ({tried}); "
                              f"{left[0]:.2f} m left")
                return False
            step = RECOVERY_STEPS[self._recovery - 1]
            if step == "back off":
                room = backoff_room(pts, self.b.backoff_distance, self.b, self.robot)
                if self.module == Module.WM or self._backoff_speed() <= 0.0 or room < BACKOFF_MIN:
                    continue                           # waiting, no reverse, or no room behind: the next step now
                self._backoff_until = stamp + room / self._backoff_speed()
            elif step == "rotate":
                if self.module == Module.WM:           # WM is waiting for the obstacle to move: it does not turn
                    return False
                if safe_turn(pts, self.robot.max_angular * self.b.recovery_turn_rate, self.b, self.robot,
                             self._start) == 0.0:
                    continue                           # no room to turn: the next step (replan) now
                self._rotate_until = stamp + self.b.recovery_turn_time
            self._tried.append(step)
            return step.startswith("replan") and self.module in (Module.GTM, Module.FSTM, Module.CFM, Module.PRM)

    def _backoff_speed(self) -> float:
        """m/s the recovery backs up at: ``backoff_speed``, no faster than the base allows (0: never)."""
        return min(self.b.backoff_speed, max(0.0, -self.robot.min_linear))

    def _theta_prev(self, pose: tuple[float, float, float]) -> float | None:
        return None if self._theta_prev_map is None else wrap(self._theta_prev_map - pose[2])

    def _switch(self, module: Module, stamp: float) -> None:
        check_transition(self.module, module)
        self.module = module
        self._aside = False
        self.debounce.reset()
        self._wait = WaitState(since=stamp, last_try=self._last_replan) if module == Module.WM else None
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

    def _target(self, gtm: GtmResult, fstm: FstmResult | None, cfm: CfmResult | None) -> np.ndarray | None:
        m = self.module
        if m == Module.GTM or (m == Module.PRM and not self._replan_failed):
            return gtm.target
        if m == Module.CFM:
            return cfm.target if cfm is not None else (fstm.subgoal if fstm is not None else gtm.target)
        if m == Module.FSTM and fstm is not None:
            return fstm.subgoal
        return None

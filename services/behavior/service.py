"""behavior: the behavior selector (GTM, FSTM, CFM, PRM, WM) turning the local map into ``cmd_vel``.

Runs one decision per ``local_map`` message and answers it with one ``cmd_vel`` carrying the same
``scan_seq`` (lockstep relies on it), plus ``behavior/state`` and ``nav/status`` (which also carries the
localizer's state from ``localizer/status``, and says first when it is lost). The robot's map-frame
pose at the grid's stamp comes from ``pose``; as with odometry in local_map, a grid waits until the pose
at its stamp is in, or ``POSE_WAIT`` seconds of grid time. PRM's detours are asked of the planner with a
``planner/replan`` query (the core stays pure: it is handed a function).
"""

from __future__ import annotations

import numpy as np

from schemas import (BehaviorState, Goal, LocalGrid, LocalizerState, LocalizerStatus, NavState, NavStatus, Path,
                     PathReason, Pose, Pose2D, ReplanReply, ReplanRequest, VelocityCommand, keys)
from services.runtime import Node, QueryError, StampMatcher, interpolate_pose, run_service, service_parser

from .controller import CONTROLLERS
from .core import Decision

POSE_WAIT = 0.5          # s of grid time to wait for the pose at a grid's stamp
MAX_PENDING_GRIDS = 10   # grids held while waiting for their pose: 1 s of local maps at 10 Hz, twice POSE_WAIT

PoseT = tuple[float, float, float]


def grid_velocity(grid: LocalGrid) -> tuple[float, float] | None:
    """The base's measured (v, w) a grid carries, or None (a map made without odometry)."""
    return None if grid.linear is None or grid.angular is None else (grid.linear, grid.angular)


class BehaviorService:
    def __init__(self, node: Node, controller: str | None = None):
        self.node = node
        self.controller = controller or node.config.behavior.controller
        self._now = 0.0          # stamp of the grid being decided (a replan request carries it)
        self.core = CONTROLLERS[self.controller](node.config, self.replan)
        # A grid is decided with the pose at its stamp; without any pose it cannot be (no fallback).
        self.sync: StampMatcher[LocalGrid, PoseT] = StampMatcher(POSE_WAIT, MAX_PENDING_GRIDS,
                                                                 interpolate=interpolate_pose)
        self.goal: Goal | None = None
        self.last_status: tuple | None = None
        self.last_published: tuple[NavState, float, str, float] | None = None
        self.localizer: LocalizerStatus | None = None
        self.pub_cmd = node.publisher(keys.CMD_VEL, VelocityCommand)
        self.pub_state = node.publisher(keys.BEHAVIOR_STATE, BehaviorState)
        self.pub_status = node.publisher(keys.NAV_STATUS, NavStatus)
        node.subscribe(keys.LOCAL_MAP, LocalGrid, self.on_grid)
        node.subscribe(keys.POSE, Pose2D, self.on_pose)
        node.subscribe(keys.GOAL, Goal, self.on_goal)
        node.subscribe(keys.PLAN, Path, self.on_plan)
        node.subscribe(keys.LOCALIZER_STATUS, LocalizerStatus, self.on_localizer, depth=2)
        node.log.info("controller %s", self.controller)
        self.journal = GoalJournal(node)
        self.resumed = False
        resumed = self.journal.load()
        if resumed is not None:
            self.on_goal(resumed)
            self.resumed = True

    # -- PRM's query, handed to the core ------------------------------------------------------------------
    def replan(self, pose: PoseT, obstacles: np.ndarray) -> np.ndarray | None:
        goal = self.goal
        req = ReplanRequest(stamp=self._now, start=Pose(x=pose[0], y=pose[1], yaw=pose[2]),
                            goal=goal.pose if goal else None, goal_id=goal.id if goal else "",
                            obstacles=np.asarray(obstacles, np.float32).reshape(-1, 2))
        try:
            reply = self.node.query(keys.PLANNER_REPLAN, req, ReplanReply, self.node.config.behavior.replan_timeout)
        except QueryError as exc:
            self.node.log.warning("replan failed: %s", exc)
            return None
        if not reply.path.ok:
            self.node.log.info("planner: %s %s", reply.path.reason.value, reply.path.message)
            return None
        return np.array(reply.path.poses)

    # -- inputs -------------------------------------------------------------------------------------------
    def on_goal(self, goal: Goal) -> None:
        self.journal.save(goal)
        self.resumed = False
        self.goal = goal
        self.core.set_goal(goal.pose.as_tuple(), goal.tolerance, goal.id)
        self.node.log.info("goal %s: (%.2f, %.2f) tol %.2f", goal.id or "-", goal.pose.x, goal.pose.y, goal.tolerance)
        self.publish_status(NavState.ACTIVE, 0.0, "waiting for a plan", goal.stamp)

    def on_plan(self, plan: Path) -> None:
        if self.goal is None or plan.goal_id != self.goal.id:
            return
        if plan.ok:
            self.core.set_plan(np.array(plan.poses), plan.goal_id)
        elif plan.reason in (PathReason.NO_PATH, PathReason.ERROR) and \
                self.core.plan_failed(plan.goal_id, f"{plan.reason.value}: {plan.message}"):
            self.node.log.warning("goal %s failed: %s", self.goal.id, self.core.failed)
            self.publish_status(NavState.FAILED, 0.0, self.core.failed, plan.stamp)

    def on_localizer(self, msg: LocalizerStatus) -> None:
        """Reported, and acted on only at the goal: local avoidance works in the odom frame and goes on;
        what a lost pose spoils (the plan, GTM's heading) is said in ``nav/status`` at once and on every
        status after; and no arrival is declared while lost (the core stands at what the pose calls the
        goal and waits)."""
        was = self.localizer.state if self.localizer is not None else None
        self.localizer = msg
        self.core.localization_lost = msg.state == LocalizerState.LOST
        if msg.state == was:
            return
        if msg.state == LocalizerState.LOST:
            self.node.log.warning("localization lost: %s", msg.message or f"spread {msg.std_xy:.2f} m, "
                                                                          f"match {msg.match:.2f}")
        elif was == LocalizerState.LOST:
            self.node.log.info("localization %s again", msg.state.value)
        if self.last_published is not None:
            self.publish_status(*self.last_published)

    def on_pose(self, msg: Pose2D) -> None:
        for grid, pose in self.sync.add_secondary(msg.stamp, msg.pose.as_tuple()):
            self.decide(grid, pose)

    def on_grid(self, grid: LocalGrid) -> None:
        for ready, pose in self.sync.add_primary(grid.stamp, grid):
            self.decide(ready, pose)

    # -- one cycle ----------------------------------------------------------------------------------------
    def decide(self, grid: LocalGrid, pose: PoseT) -> None:
        self._now = grid.stamp
        if self.resumed and not self.core.planned and self.goal is not None:
            self.resume_plan(pose)
        try:
            d: Decision = self.core.step(grid.stamp, pose, np.asarray(grid.points, dtype=np.float64),
                                         grid.resolution, grid_velocity(grid))
        except Exception:
            # A bug in the core must not leave the base running on its last command, nor stall lockstep:
            # answer this grid with a stop, say why, and try again on the next one.
            self.node.log.exception("decision failed on grid %d; commanding a stop", grid.seq)
            self.pub_cmd.put(VelocityCommand(stamp=grid.stamp, seq=grid.seq, linear=0.0, angular=0.0,
                                             source="ERROR", scan_seq=grid.scan_seq))
            return
        self.pub_cmd.put(VelocityCommand(stamp=grid.stamp, seq=grid.seq, linear=d.linear, angular=d.angular,
                                         source=d.module.value, scan_seq=grid.scan_seq))
        gaps = np.asarray(d.gaps, np.float32).reshape(-1, 3) if d.gaps is not None else None
        self.pub_state.put(BehaviorState(
            stamp=grid.stamp, seq=grid.seq, module=d.module, previous=d.previous, event=d.event,
            reason=d.reason, subgoal=Pose(x=d.subgoal[0], y=d.subgoal[1]) if d.subgoal is not None else None,
            gaps=gaps, path=np.asarray(d.path, np.float32).reshape(-1, 2) if d.path is not None else None,
            front_distance=min(max(0.0, d.front_distance), 1e3), linear=d.linear, angular=d.angular,
            scan_seq=grid.scan_seq))
        if d.event:
            self.node.log.info("%s: %s -> %s: %s", d.event, d.previous.value, d.module.value, d.reason)
        if self.goal is not None:
            self.publish_status(d.nav_state, d.distance_left, d.reason, grid.stamp)

    def resume_plan(self, pose: PoseT) -> None:
        """A goal resumed from the journal has no plan message coming: ask the planner for one."""
        self.resumed = False
        path = self.replan(pose, np.zeros((0, 2), np.float32))
        if path is not None and self.goal is not None:
            self.core.set_plan(path, self.goal.id)
            self.node.log.info("goal %s resumed with a new plan (%d poses)", self.goal.id, len(path))

    def publish_status(self, state: NavState, distance_left: float, message: str, stamp: float) -> None:
        if state in (NavState.SUCCEEDED, NavState.FAILED):
            self.journal.clear()
        self.last_published = (state, distance_left, message, stamp)
        goal_id = self.goal.id if self.goal else ""
        loc = self.localizer
        if loc is not None and loc.state == LocalizerState.LOST and state in (NavState.ACTIVE, NavState.WAITING):
            message = f"localization lost ({loc.message or f'spread {loc.std_xy:.2f} m'}); {message}"
        self.pub_status.put(NavStatus(stamp=stamp, state=state, goal_id=goal_id,
                                      distance_left=max(0.0, float(distance_left)), message=message,
                                      localization=loc.state if loc is not None else None))
        key = (state, goal_id)
        if key != self.last_status:
            self.last_status = key
            self.node.log.info("nav %s%s", state.value, f" ({goal_id})" if goal_id else "")


class GoalJournal:
    """The active goal on disk (services/runtime/state_store.py), so a restarted behavior resumes it."""

    NAME = "goal"

    def __init__(self, node: Node):
        from services.runtime.state_store import StateStore

        self.node = node
        self.store = StateStore(node.keys.robot)

    def load(self) -> Goal | None:
        import base64

        from services.runtime.state_store import StateError

        try:
            rec = self.store.get(self.NAME)
            goal = Goal.decode(base64.b64decode(rec["goal"])) if rec else None
        except (StateError, KeyError, ValueError) as exc:
            self.node.log.warning("goal journal unreadable (%s): no goal resumed", exc)
            return None
        if goal is not None:
            self.node.log.warning("resuming goal %s from the journal", goal.id)
        return goal

    def save(self, goal: Goal) -> None:
        import base64

        self.store.put(self.NAME, {"goal": base64.b64encode(goal.encode()).decode()})

    def clear(self) -> None:
        self.store.delete(self.NAME)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("behavior", "Behavior selector: GTM, FSTM, CFM, PRM, WM -> cmd_vel.")
    parser.add_argument("--controller", choices=tuple(CONTROLLERS),
                        help="a controller of services/behavior/controller.py (the paper's selector, the DWA "
                             "baseline); overrides behavior.controller")
    return run_service("behavior", parser, lambda node, args: BehaviorService(node, args.controller), argv)

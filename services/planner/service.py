"""The planner service: the Zenoh shell around ``PlannerCore``.

Inputs: ``goal`` (Goal) and ``pose`` (Pose2D, the robot in the map frame). On a goal it plans from the
latest pose (or, with no pose yet, from the first one that arrives) and publishes ``plan``: a Path with
reason GOAL, or NO_PATH / ERROR with the reason in ``message`` and no poses.

``planner/replan`` (ReplanRequest -> ReplanReply) serves PRM: the request's obstacles go into the replan
layer at the request's stamp, a path is planned from ``request.start`` to ``request.goal`` (or the current
goal), returned, and published on ``plan`` with reason REPLAN. Requests are answered one at a time in
arrival order (the runtime runs every handler on the main thread). The service only ever serves its own
robot namespace, so another robot's requests never reach this map.

With ``planner.learn_from_laser``, ``scan`` (LaserScan) is also read: each scan is put into the map frame
at the ``pose`` of its stamp (it waits for that pose, or ``POSE_WAIT`` s of scan time, as behavior's grids
do) and given to the core's learned layer, which clears what the scan sees through and marks what it hits
(walls the map does not show), so later plans and replans go around them. A replan request carries the
robot's pose at its stamp; the scans up to that stamp are learned with it before the plan, so in lockstep
a replan sees exactly the scans before it, whatever order the messages took. While the localizer reports
``lost`` or ``global`` on ``localizer/status`` (LocalizerStatus), no scan is learned: at a wrong pose a
scan would mark walls where there are none and clear the real ones. Without a localizer (truth or odometry
as the pose) nothing is heard there and every scan is learned.

Time: the core is handed message stamps (the goal's, the pose's, the request's), never the wall clock.
"""

from __future__ import annotations

import argparse

from schemas import (Goal, LaserScan, LocalizerState, LocalizerStatus, Path, PathReason, Pose2D, ReplanReply,
                     ReplanRequest, keys)
from services.runtime import Node, StampMatcher, interpolate_pose, run_service, service_parser
from navlib import scenario as scenarios
from navlib.geometry import compose
from navlib.mapio import MapError
from navlib.maps import OccupancyGrid

from .core import NO_PATH, OK, PlannerCore, PlanResult

NAME = "planner"
POSE_WAIT = 0.5          # s of scan time a scan waits for the pose at its stamp (behavior's grids wait as long)
MAX_PENDING_SCANS = 10   # scans held meanwhile: 1 s at 10 Hz
UNTRUSTED = (LocalizerState.LOST.value, LocalizerState.GLOBAL.value)   # poses no scan is learned at


class PlannerService:
    def __init__(self, node: Node, grid: OccupancyGrid):
        self.node = node
        cfg = node.config
        self.core = PlannerCore(grid, cfg.planner, cfg.robot, cfg.local_map.clear_on_max_range)
        self.goal: Goal | None = None
        self.pose: Pose2D | None = None
        self.waiting_for_pose = False
        self._seq = 0
        self.pub_plan = node.publisher(keys.PLAN, Path)
        node.subscribe(keys.GOAL, Goal, self.on_goal)
        node.subscribe(keys.POSE, Pose2D, self.on_pose)
        node.queryable(keys.PLANNER_REPLAN, ReplanRequest, self.on_replan)
        self.walls = WallJournal(node, cfg.planner.replan_memory)
        for stamp, points in self.walls.load():
            self.core.register_obstacles(points, stamp)
        # scans waiting for the pose at their stamp; None without the learned layer (no scan is read)
        self.sync: StampMatcher[LaserScan, tuple] | None = None
        self.localization = ""                  # the localizer's last state ("" while none is heard)
        self.unlearned = 0                      # scans not learned because the localizer did not track
        if cfg.planner.learn_from_laser:
            self.sync = StampMatcher(POSE_WAIT, MAX_PENDING_SCANS, interpolate=interpolate_pose)
            node.subscribe(keys.SCAN, LaserScan, self.on_scan, depth=MAX_PENDING_SCANS)
            node.subscribe(keys.LOCALIZER_STATUS, LocalizerStatus, self.on_localizer_status)
        rows, cols = grid.shape
        node.log.info("map %s: %d x %d cells at %.3f m, inflation %.2f m", grid.source or "-", cols, rows,
                      grid.resolution, self.core.inflation)

    # -- inputs -----------------------------------------------------------------------------------------
    def on_pose(self, msg: Pose2D) -> None:
        self.pose = msg
        if self.sync is not None:
            self._learn(self.sync.add_secondary(msg.stamp, msg.pose.as_tuple()))
        if self.waiting_for_pose and self.goal is not None:
            self.waiting_for_pose = False
            self._plan_for_goal(self.goal, msg)

    def on_scan(self, scan: LaserScan) -> None:
        self._learn(self.sync.add_primary(scan.stamp, scan))

    def on_localizer_status(self, msg: LocalizerStatus) -> None:
        state = LocalizerState(msg.state).value
        if state == self.localization:
            return
        if state in UNTRUSTED:
            self.node.log.warning("localizer %s: scans are not learned until it tracks again", state)
        elif self.localization in UNTRUSTED:
            self.node.log.info("localizer %s: learning from the laser again (%d scans left out)", state,
                               self.unlearned)
        self.localization = state

    def _learn(self, ready: list[tuple[LaserScan, tuple]]) -> None:
        if self.localization in UNTRUSTED:
            self.unlearned += len(ready)
            return
        for scan, pose in ready:
            self.core.learn_scan(compose(pose, scan.sensor_pose.as_tuple()), scan.ranges, scan.angles,
                                 scan.range_min, scan.range_max, scan.stamp)

    def on_goal(self, goal: Goal) -> None:
        self.goal = goal
        if self.pose is None:
            self.waiting_for_pose = True
            self.node.log.info("goal %s: waiting for the first pose to plan from", goal.id or "-")
            return
        self._plan_for_goal(goal, self.pose)

    def _plan_for_goal(self, goal: Goal, pose: Pose2D) -> None:
        stamp = max(goal.stamp, pose.stamp)
        p, g = pose.pose, goal.pose
        result = self.core.plan((p.x, p.y), (g.x, g.y), stamp, g.yaw if goal.use_yaw else None)
        self._publish(self._path(result, PathReason.GOAL, goal.id, stamp))

    def on_replan(self, req: ReplanRequest) -> ReplanReply:
        # The request's start is the robot's pose at its stamp: the scans waiting for it are learned first.
        if self.sync is not None:
            self._learn(self.sync.add_secondary(req.stamp, req.start.as_tuple()))
        registered = self.core.register_obstacles(req.obstacles, req.stamp)
        if len(req.obstacles):
            self.walls.add(req.stamp, req.obstacles)
        goal_pose = req.goal if req.goal is not None else (self.goal.pose if self.goal else None)
        goal_id = req.goal_id or (self.goal.id if self.goal and req.goal is None else "")
        if goal_pose is None:
            result = PlanResult("error", message="replan without a goal: the request has none and no goal "
                                                 "has been received")
        else:
            use_yaw = req.goal is None and self.goal is not None and self.goal.use_yaw
            result = self.core.plan((req.start.x, req.start.y), (goal_pose.x, goal_pose.y), req.stamp,
                                    goal_pose.yaw if use_yaw else None)
        path = self._path(result, PathReason.REPLAN, goal_id, req.stamp)
        self._publish(path)
        self.node.log.info("replan: %d cells registered (%d in the layer), %s in %.1f ms%s", registered,
                           self.core.replan_cells(req.stamp), result.status, result.plan_time * 1e3,
                           f": {result.message}" if result.message else "")
        return ReplanReply(stamp=req.stamp, path=path, registered=registered, plan_time=result.plan_time)

    # -- output -----------------------------------------------------------------------------------------
    def _path(self, result: PlanResult, ok_reason: PathReason, goal_id: str, stamp: float) -> Path:
        self._seq += 1
        if result.status == OK:
            return Path(stamp=stamp, seq=self._seq, poses=result.poses, goal_id=goal_id, reason=ok_reason,
                        message=result.message)
        reason = PathReason.NO_PATH if result.status == NO_PATH else PathReason.ERROR
        return Path(stamp=stamp, seq=self._seq, poses=[], goal_id=goal_id, reason=reason, message=result.message)

    def _publish(self, path: Path) -> None:
        self.pub_plan.put(path)
        if path.ok:
            self.node.log.info("plan for goal %s (%s): %d poses", path.goal_id or "-", path.reason.value,
                               len(path.poses))
        else:
            self.node.log.warning("plan for goal %s: %s: %s", path.goal_id or "-", path.reason.value,
                                  path.message)


class WallJournal:
    """PRM's registered walls on disk with their registration stamps (services/runtime/state_store.py), so
    a restarted planner gets them back with the lifetime they had left."""

    NAME = "walls"

    def __init__(self, node: Node, memory: float):
        from services.runtime.state_store import StateStore

        self.node = node
        self.memory = memory
        self.store = StateStore(node.keys.robot)
        self.entries: list[tuple[float, list]] = []

    def load(self):
        import numpy as np

        from services.runtime.state_store import StateError

        try:
            rec = self.store.get(self.NAME) or {}
            self.entries = [(float(t), pts) for t, pts in rec.get("entries", [])]
            out = [(t, np.asarray(pts, np.float32).reshape(-1, 2)) for t, pts in self.entries]
        except (StateError, TypeError, ValueError) as exc:
            self.node.log.warning("wall journal unreadable (%s): starting without PRM's walls", exc)
            return []
        if out:
            self.node.log.warning("restored %d registrations of PRM walls from the journal", len(out))
        return out

    def add(self, stamp: float, points) -> None:
        newest = max([stamp] + [t for t, _ in self.entries])
        self.entries = [(t, p) for t, p in self.entries if newest - self.memory <= t <= newest] + \
            [(stamp, [[float(x), float(y)] for x, y in points])]
        self.store.put(self.NAME, {"entries": self.entries})


def build_parser() -> argparse.ArgumentParser:
    parser = service_parser(NAME, "Global planner: plans on goal, serves planner/replan for PRM.")
    g = parser.add_argument_group("planner").add_mutually_exclusive_group(required=True)
    g.add_argument("--scenario", metavar="NAME_OR_PATH",
                   help="plan on this scenario's world, rasterized at planner.resolution")
    g.add_argument("--map", metavar="FILE.yaml", help="plan on a ROS map_server map (YAML + PGM/PNG)")
    return parser


def main(argv: list[str] | None = None) -> int:
    def setup(node: Node, args: argparse.Namespace) -> PlannerService:
        try:
            grid = scenarios.service_map(args.map, args.scenario, node.config.planner.resolution)
        except (MapError, scenarios.ScenarioError, ValueError) as exc:
            node.log.error("%s", exc)
            raise SystemExit(2) from None
        return PlannerService(node, grid)

    return run_service(NAME, build_parser(), setup, argv)

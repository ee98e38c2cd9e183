"""localizer: the Zenoh shell around ``core.Localizer``.

Inputs: ``scan`` (LaserScan, the laser's pose in the base frame in ``sensor_pose``), ``odom`` (Odometry)
and ``initialpose`` (InitialPose: a pose and spread, or global localization). The map is the scenario's,
loaded as the planner loads it (``--map`` map_server YAML, or ``--scenario``: the planner's map, the
primitives rasterized at ``localizer.map_resolution``).

Outputs, once per scan and stamped with the scan's stamp: ``pose`` (Pose2D with covariance, map frame),
``map_odom`` (MapOdom, the map -> odom correction) and ``localizer/status`` (LocalizerStatus: tracking,
global, lost, initializing). A scan is matched with the odometry at its stamp as local_map does (wait
up to ``localizer.odom_wait`` of scan time, then the latest).

Before the first scan the initial pose (from ``--scenario``'s start or ``--initial``) is published every
``INITIAL_REPUBLISH`` wall seconds at stamp 0, so the planner can plan while a lockstep simulator holds
at t = 0 waiting for the plan.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from schemas import (InitialPose, LaserScan, LocalizerState, LocalizerStatus, MapOdom, Odometry, Pose, Pose2D,
                     keys)
from services.runtime import Node, StampMatcher, interpolate_pose, run_service, service_parser
from navlib import scenario as scenarios
from navlib.mapio import MapError
from navlib.maps import OccupancyGrid

from .core import Estimate, Localizer, LocalizerError

NAME = "localizer"
MAX_PENDING_SCANS = 20        # scans waiting for odometry (2 s at 10 Hz: far beyond odom_wait)
INITIAL_REPUBLISH = 0.2       # wall s between initial-pose messages until the first scan


def _pose(p) -> Pose:
    return Pose(x=float(p[0]), y=float(p[1]), yaw=float(p[2]))


class LocalizerService:
    def __init__(self, node: Node, grid: OccupancyGrid, initial: tuple[float, float, float] | None,
                 global_start: bool = False):
        self.node = node
        cfg = node.config.localizer
        self.core = Localizer(grid, cfg)
        self.sync: StampMatcher[LaserScan, tuple] = StampMatcher(cfg.odom_wait, MAX_PENDING_SCANS,
                                                                 interpolate=interpolate_pose,
                                                                 fallback=(0.0, 0.0, 0.0))
        self.pub_pose = node.publisher(keys.POSE, Pose2D)
        self.pub_map_odom = node.publisher(keys.MAP_ODOM, MapOdom)
        self.pub_status = node.publisher(keys.LOCALIZER_STATUS, LocalizerStatus)
        self.scans = 0
        self.last_state: str | None = None
        if global_start:
            self.core.set_global()
        elif initial is not None:
            self.core.set_pose(initial)
        self.initial = initial if not global_start else None
        node.subscribe(keys.SCAN, LaserScan, self.on_scan)
        node.subscribe(keys.ODOM, Odometry, self.on_odom)
        node.subscribe(keys.INITIAL_POSE, InitialPose, self.on_initial_pose)
        node.every(INITIAL_REPUBLISH, self.publish_initial)
        rows, cols = grid.shape
        node.log.info("map %s: %d x %d cells at %.3f m; %s", grid.source or "-", cols, rows, grid.resolution,
                      "global localization" if global_start else
                      f"initial pose {initial}" if initial else "waiting for initialpose")

    # -- inputs -----------------------------------------------------------------------------------------
    def on_initial_pose(self, msg: InitialPose) -> None:
        if msg.global_localization:
            self.core.set_global()
            self.node.log.info("global localization: the next scan is matched against the whole map, "
                               "%d particles drawn from its best poses", self.core.cfg.global_particles)
            return
        p = msg.pose
        self.core.set_pose(p.as_tuple(), msg.std_xy or None, msg.std_yaw or None)
        self.node.log.info("initial pose (%.2f, %.2f, %.1f deg)", p.x, p.y, math.degrees(p.yaw))

    def on_odom(self, msg: Odometry) -> None:
        for scan, pose in self.sync.add_secondary(msg.stamp, msg.pose.as_tuple()):
            self.process(scan, pose)

    def on_scan(self, scan: LaserScan) -> None:
        for ready, pose in self.sync.add_primary(scan.stamp, scan):
            self.process(ready, pose)

    # -- one cycle --------------------------------------------------------------------------------------
    def process(self, scan: LaserScan, odom: tuple[float, float, float]) -> None:
        try:
            est = self.core.update(scan.stamp, odom, scan.ranges, scan.angles, scan.range_min, scan.range_max,
                                   scan.sensor_pose.as_tuple())
        except LocalizerError as exc:
            self.node.log.warning("scan %d ignored: %s", scan.seq, exc)
            return
        self.scans += 1
        if est.warning:
            self.node.log.warning("scan %d: %s", scan.seq, est.warning)
        self.publish(est, scan.stamp, scan.seq)

    def publish(self, est: Estimate, stamp: float, seq: int) -> None:
        if est.status != LocalizerState.INITIALIZING.value:
            self.pub_pose.put(Pose2D(stamp=stamp, seq=seq, pose=_pose(est.pose),
                                     covariance=np.asarray(est.covariance, np.float64)))
            self.pub_map_odom.put(MapOdom(stamp=stamp, seq=seq, transform=_pose(est.map_odom)))
        cov = est.covariance
        self.pub_status.put(LocalizerStatus(
            stamp=stamp, seq=seq, state=est.status, particles=est.particles,
            std_xy=math.sqrt(max(0.0, cov[0, 0], cov[1, 1])), std_yaw=math.sqrt(max(0.0, cov[2, 2])),
            match=min(1.0, max(0.0, est.match)), beams_used=est.beams_used, beams_skipped=est.beams_skipped,
            updated=est.updated, learned_cells=est.learned, message=est.warning))
        if est.status != self.last_state:
            self.last_state = est.status
            self.node.log.info("state %s (%d particles, match %.2f)", est.status, est.particles, est.match)

    def publish_initial(self) -> None:
        if self.scans == 0 and self.initial is not None:
            self.pub_pose.put(Pose2D(stamp=0.0, pose=_pose(self.initial),
                                     covariance=np.asarray(self.core.s.covariance, np.float64)))


def build_parser() -> argparse.ArgumentParser:
    parser = service_parser(NAME, "Monte Carlo localization: pose from scan, odom and the map.")
    g = parser.add_argument_group("localizer")
    src = g.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", metavar="NAME_OR_PATH",
                     help="localize in this scenario's map; the initial pose is its start")
    src.add_argument("--map", metavar="FILE.yaml", help="localize in a ROS map_server map (YAML + PGM/PNG)")
    init = g.add_mutually_exclusive_group()
    init.add_argument("--initial", nargs=3, type=float, metavar=("X", "Y", "YAW"),
                      help="initial pose in the map frame (m, m, rad); overrides the scenario's start")
    init.add_argument("--global", dest="global_start", action="store_true",
                      help="start with global localization (the first scan matched against the whole map)")
    return parser


def main(argv: list[str] | None = None) -> int:
    def setup(node: Node, args: argparse.Namespace) -> LocalizerService:
        try:
            grid = scenarios.service_map(args.map, args.scenario, node.config.localizer.map_resolution)
            initial = tuple(args.initial) if args.initial else None
            if initial is None and args.scenario and not args.global_start:
                initial = tuple(float(v) for v in scenarios.load(args.scenario).robot.start)
            return LocalizerService(node, grid, initial, args.global_start)
        except (MapError, scenarios.ScenarioError, LocalizerError, ValueError) as exc:
            node.log.error("%s", exc)
            raise SystemExit(2) from None

    return run_service(NAME, build_parser(), setup, argv)

"""local_map: the paper's local grid map (update + renew steps) from ``scan`` and ``odom``.

A scan is processed with the odometry at the scan's own stamp. Odometry reaches us through motor_bridge
and may arrive after the scan, so scans wait in a short queue until odometry at or after their stamp is
in (exact in lockstep); if none comes within ``local_map.odom_wait`` seconds of scan time, the latest
odometry is used (a laser run without a base, or a base that stopped publishing). One ``local_map``
message answers each scan, carrying its ``scan_seq``.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from schemas import LaserScan, LocalGrid, Odometry, Pose, keys
from services.runtime import Node, StampBuffer, run_service, service_parser

from .core import LocalMapCore

MAX_PENDING_SCANS = 20


PoseT = tuple[float, float, float]


def interpolate_pose(a: PoseT, b: PoseT, f: float) -> PoseT:
    dyaw = float(np.arctan2(np.sin(b[2] - a[2]), np.cos(b[2] - a[2])))
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dyaw)


class LocalMapService:
    def __init__(self, node: Node):
        self.node = node
        cfg = node.config
        self.core = LocalMapCore(cfg.local_map, cfg.robot)
        self.odom: StampBuffer[PoseT] = StampBuffer(horizon=5.0)
        self.pending: deque[LaserScan] = deque()
        self.pub = node.publisher(keys.LOCAL_MAP, LocalGrid)
        node.subscribe(keys.SCAN, LaserScan, self.on_scan)
        node.subscribe(keys.ODOM, Odometry, self.on_odom)

    def on_odom(self, msg: Odometry) -> None:
        self.odom.add(msg.stamp, msg.pose.as_tuple())
        self.drain()

    def on_scan(self, scan: LaserScan) -> None:
        self.pending.append(scan)
        while len(self.pending) > MAX_PENDING_SCANS:
            dropped = self.pending.popleft()
            self.node.log.warning("dropping scan %d: no odometry for it", dropped.seq)
        self.drain()

    def drain(self) -> None:
        wait = self.node.config.local_map.odom_wait
        while self.pending:
            scan = self.pending[0]
            newest_scan = self.pending[-1].stamp
            if self.odom.covers(scan.stamp):
                pose = self.odom.at(scan.stamp, interpolate_pose)
            elif newest_scan - scan.stamp >= wait:
                latest = self.odom.latest
                pose = latest[1] if latest else (0.0, 0.0, 0.0)
            else:
                return
            self.pending.popleft()
            self.process(scan, pose)

    def process(self, scan: LaserScan, pose: tuple[float, float, float]) -> None:
        self.core.process(scan.stamp, pose, scan.ranges, scan.angles, scan.range_min, scan.range_max,
                          scan.sensor_pose.as_tuple())
        cfg = self.node.config.local_map
        self.pub.put(LocalGrid(stamp=scan.stamp, seq=scan.seq, origin=Pose(x=pose[0], y=pose[1], yaw=pose[2]),
                               resolution=cfg.resolution, size=cfg.size, points=self.core.points(),
                               ages=self.core.ages(), scan_seq=scan.seq))


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("local_map", "Local grid map (update + renew steps) from scan and odom.")
    return run_service("local_map", parser, lambda node, args: LocalMapService(node), argv)

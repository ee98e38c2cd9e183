"""local_map: the paper's local grid map (update + renew steps) from ``scan`` and ``odom``.

A scan is processed with the odometry at the scan's own stamp. Odometry reaches us through motor_bridge
and may arrive after the scan, so scans wait in a short queue until odometry at or after their stamp is
in (exact in lockstep); if none comes within ``local_map.odom_wait`` seconds of scan time, the latest
odometry is used (a laser run without a base, or a base that stopped publishing). One ``local_map``
message answers each scan, carrying its ``scan_seq``.
"""

from __future__ import annotations

from schemas import LaserScan, LocalGrid, Odometry, Pose, keys
from services.runtime import Node, StampGate, StampMatcher, interpolate_odom, run_service, service_parser
from services.runtime.config import LocalMapConfig

from .core import LocalMapCore

MAX_PENDING_SCANS = 20
NO_ODOMETRY = (0.0, 0.0, 0.0, None, None)   # a laser alone: the map is made at the odom origin, speeds unknown


def odom_state(msg: Odometry) -> tuple:
    """What a scan is matched with: (x, y, yaw, linear, angular) of the odometry (``interpolate_odom``)."""
    return (msg.pose.x, msg.pose.y, msg.pose.yaw, msg.linear, msg.angular)


def make_grid(core: LocalMapCore, scan: LaserScan, state: tuple, cfg: LocalMapConfig) -> LocalGrid:
    """The scan into the map at the odometry ``state`` (:func:`odom_state`), and the grid to publish: the
    map in the base frame of that pose, with the base's measured speeds then."""
    x, y, yaw, linear, angular = state
    core.process(scan.stamp, (x, y, yaw), scan.ranges, scan.angles, scan.range_min, scan.range_max,
                 scan.sensor_pose.as_tuple())
    return LocalGrid(stamp=scan.stamp, seq=scan.seq, origin=Pose(x=x, y=y, yaw=yaw), resolution=cfg.resolution,
                     size=cfg.size, points=core.points(), ages=core.ages(), scan_seq=scan.seq, linear=linear,
                     angular=angular)


class LocalMapService:
    def __init__(self, node: Node):
        self.node = node
        cfg = node.config
        self.core = LocalMapCore(cfg.local_map, cfg.robot)
        self.sync: StampMatcher[LaserScan, tuple] = StampMatcher(
            cfg.local_map.odom_wait, MAX_PENDING_SCANS, interpolate=interpolate_odom, fallback=NO_ODOMETRY)
        # A scan stamped far from odometry's clock is refused and counted: one stamped 0 must not wipe the
        # map (stamps going back = a restart), one stamped 1e12 must not hold the queue waiting for odometry.
        self.gate = StampGate(cfg.local_map.max_stamp_lag, cfg.local_map.max_stamp_lead)
        self.pub = node.publisher(keys.LOCAL_MAP, LocalGrid)
        # Depth 2: a laser flood is thinned to the newest scans, decisions never work through a backlog.
        node.subscribe(keys.SCAN, LaserScan, self.on_scan, depth=2)
        node.subscribe(keys.ODOM, Odometry, self.on_odom)

    def on_odom(self, msg: Odometry) -> None:
        self.gate.reference(msg.stamp)
        for scan, state in self.sync.add_secondary(msg.stamp, odom_state(msg)):
            self.pub.put(make_grid(self.core, scan, state, self.node.config.local_map))

    def on_scan(self, scan: LaserScan) -> None:
        why = self.gate.check(scan.stamp)
        if why:
            self.node.reject(keys.SCAN, f"stamp {scan.stamp:.3f} {why} the odometry clock {self.gate.clock:.3f}")
            return
        for ready, state in self.sync.add_primary(scan.stamp, scan):
            self.pub.put(make_grid(self.core, ready, state, self.node.config.local_map))


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("local_map", "Local grid map (update + renew steps) from scan and odom.")
    return run_service("local_map", parser, lambda node, args: LocalMapService(node), argv)

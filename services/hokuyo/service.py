"""hokuyo: a Hokuyo laser (URG-04LX on USB serial, UST/UTM on TCP 10940) published as ``scan``.

The same ``schemas.LaserScan`` as sensor_sim: angles from the sensor's PP reply
(angle(step) = (step - AFRT) * 2 pi / ARES), ranges in metres, NaN where the sensor reported an error,
``stamp`` the host time (``time.monotonic``, the clock motor_bridge's p2os backend stamps odometry with)
at which the sensor took the scan, from its own clock synced by TM round trips.

The serial session runs on its own thread (its reads block on the port); each scan is published from
there, which Zenoh allows, so a slow handler elsewhere never delays a scan. Start it with
``python -m services.hokuyo --port /dev/ttyACM0`` (or ``--port socket://192.168.0.10:10940``).
"""

from __future__ import annotations

import argparse
import threading

from schemas import LaserScan, Pose, keys
from services.runtime import Node, run_service, service_parser

from .driver import DeviceInfo, HokuyoDriver, Scan

STATS_PERIOD = 10.0     # s between log lines with the driver's counters
CLOSE_WAIT = 1.0        # s close() waits for the session thread's QT (its reads return every 0.1 s): well
                        #   inside the runtime's SHUTDOWN_GRACE, so the session and the node still close


def parse_mount(text: str) -> Pose:
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--mount {text!r}: expected X,Y,YAW (m, m, rad)") from None
    return Pose(x=x, y=y, yaw=yaw)


class HokuyoService:
    def __init__(self, node: Node, args: argparse.Namespace):
        self.node = node
        self.mount: Pose = args.mount
        self.frame = args.frame
        self.pub_scan = node.publisher(keys.SCAN, LaserScan)
        self.driver = HokuyoDriver(args.port, baudrate=args.baudrate, first_step=args.first_step,
                                   last_step=args.last_step, cluster=args.cluster, log=node.log)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="hokuyo", daemon=True)
        self._thread.start()
        node.every(STATS_PERIOD, self.log_stats)
        node.log.info("laser on %s, mounted at (%.3f, %.3f, %.3f) in base", args.port, self.mount.x,
                      self.mount.y, self.mount.yaw)

    def _run(self) -> None:
        try:
            self.driver.run(self.publish, lambda: self._stop or self.node.stopping)
        except Exception:
            self.node.log.exception("laser driver failed")
            self.node.stop()

    def publish(self, scan: Scan, info: DeviceInfo) -> None:
        p = info.params
        self.pub_scan.put(LaserScan(stamp=scan.stamp, seq=scan.seq, frame=self.frame,
                                    angle_min=info.angle_min, angle_increment=info.angle_increment,
                                    range_min=p.dmin / 1000.0, range_max=p.dmax / 1000.0, ranges=scan.ranges,
                                    scan_time=p.scan_period, sensor_pose=self.mount))

    def log_stats(self) -> None:
        stats = dict(self.driver.stats)
        if stats:
            self.node.log.info("laser: %s", ", ".join(f"{k} {v}" for k, v in sorted(stats.items())))

    def close(self) -> None:
        """Stop the session thread; it sends QT and closes the port. A thread still busy after
        ``CLOSE_WAIT`` (a write to a wedged port) is left to die with the process (it is a daemon)."""
        self._stop = True
        self._thread.join(CLOSE_WAIT)
        if self._thread.is_alive():
            self.node.log.warning("laser session still busy after %.1f s; leaving it", CLOSE_WAIT)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("hokuyo", "Hokuyo SCIP 2.0 laser (URG-04LX serial, UST/UTM TCP) -> scan.")
    g = parser.add_argument_group("laser")
    g.add_argument("--port", required=True,
                   help="pyserial URL: /dev/ttyACM0 (URG-04LX), socket://192.168.0.10:10940 (UST-10LX, UTM-30LX)")
    g.add_argument("--baudrate", type=int, default=115200,
                   help="serial speed (ignored by USB CDC-ACM and TCP; RS-232 URGs: 19200..750000)")
    g.add_argument("--mount", type=parse_mount, default=Pose(), metavar="X,Y,YAW",
                   help="the laser's pose in the base frame (m, m, rad; default 0,0,0)")
    g.add_argument("--frame", default="laser", help="frame name carried in the scan (default laser)")
    g.add_argument("--first-step", type=int, help="first step to measure (default: PP's AMIN)")
    g.add_argument("--last-step", type=int, help="last step to measure (default: PP's AMAX)")
    g.add_argument("--cluster", type=int, default=1, help="steps merged into one reading (default 1)")

    def setup(node: Node, args: argparse.Namespace) -> HokuyoService:
        return HokuyoService(node, args)

    return run_service("hokuyo", parser, setup, argv)

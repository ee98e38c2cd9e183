"""motor_bridge: ``cmd_vel`` -> the base, with limits, watchdog, collision monitor and e-stop; odometry -> ``odom``.

Backends (``motor_bridge.backend`` in the config, or ``--backend``):
- ``sim``: publishes ``base/cmd`` for sensor_sim and turns its ``base/state`` into ``odom``.
- ``p2os``: drives a Pioneer (P2OS/ARCOS) over a serial port or TCP (``--port``, a pyserial URL).

The watchdog's clock (``--watchdog-clock``): ``receive`` = this process's monotonic clock when a message
arrives (realtime, hardware); ``base`` = the base's latest reported time (lockstep simulation, where
wall time means nothing). The e-stop is engaged by ``estop`` and released only by ``estop/release``
(the router's ACL lets only the operator identity put that key); its state is journalled in the state
directory, so a restarted motor_bridge comes back engaged. ``motor_bridge/status`` says what was done.
"""

from __future__ import annotations

import time

from schemas import (BaseCommand, BaseState, EStop, LaserScan, MotorBridgeStatus, Odometry, Pose, SimClock,
                     VelocityCommand, keys)
from navlib.beams import scan_points
from services.runtime import Node, run_service, service_parser
from services.runtime.state_store import StateError, StateStore

from .core import MotorBridgeCore, Output

POLL_PERIOD = 0.02     # s between reads of a hardware backend
STATUS_PERIOD = 0.5    # s between status messages (and on every change of the e-stop)
ESTOP_RECORD = "estop"


class MotorBridgeService:
    def __init__(self, node: Node, backend: str, port: str | None, baudrate: int, clock: str):
        self.node = node
        cfg = node.config
        self.clock = clock
        self.store = StateStore(node.keys.robot)
        engaged, reason = self._load_estop()
        self.core = MotorBridgeCore(cfg.robot, cfg.motor_bridge, cfg.collision_monitor,
                                    estopped=engaged, estop_reason=reason)
        self.pub_odom = node.publisher(keys.ODOM, Odometry)
        self.pub_status = node.publisher(keys.MOTOR_BRIDGE_STATUS, MotorBridgeStatus)
        self.odom_seq = 0
        self.hardware = None
        if backend == "sim":
            self.pub_base = node.publisher(keys.BASE_CMD, BaseCommand)
            node.subscribe(keys.BASE_STATE, BaseState, self.on_base_state)
            if clock == "receive":
                self._clock_warned = False
                node.subscribe(keys.SIM_CLOCK, SimClock, self.on_sim_clock, depth=1)
        else:
            if not port:
                raise SystemExit("motor_bridge: --port URL is required with the p2os backend")
            from .p2os import P2OSBackend

            self.hardware = P2OSBackend(port, baudrate=baudrate, log=node.log, max_linear=cfg.robot.max_linear,
                                        min_linear=cfg.robot.min_linear, max_angular=cfg.robot.max_angular)
            self.hardware.begin()
            node.every(POLL_PERIOD, self.poll_hardware)
        # Starts stopped: the base is told 0 before anything else.
        self.send(Output(0.0, 0.0, "estop" if engaged else "start"), 0.0, -1)
        node.subscribe(keys.CMD_VEL, VelocityCommand, self.on_cmd_vel)
        node.subscribe(keys.SCAN, LaserScan, self.on_scan, depth=2)   # the newest scans only
        node.subscribe(keys.ESTOP, EStop, self.on_estop)
        node.subscribe(keys.ESTOP_RELEASE, EStop, self.on_estop_release)
        if clock == "receive":
            node.every(cfg.motor_bridge.check_period, self.check_watchdog)
        node.every(STATUS_PERIOD, self.publish_status)
        node.log.info("backend %s%s, watchdog %.2fs on the %s clock, e-stop %s", backend,
                      f" on {port}" if port else "", cfg.motor_bridge.watchdog, clock,
                      f"ENGAGED ({reason})" if engaged else "released")

    def close(self) -> None:
        # Whatever stops this process, the base is told to stop first.
        try:
            self.send(Output(0.0, 0.0, "shutdown"), self.core.base_time or 0.0, -1)
        finally:
            if self.hardware is not None:
                self.hardware.close()

    # -- e-stop journal -----------------------------------------------------------------------------------
    def _load_estop(self) -> tuple[bool, str]:
        try:
            rec = self.store.get(ESTOP_RECORD)
        except StateError as exc:
            self.node.log.error("e-stop journal unreadable (%s): starting ENGAGED", exc)
            return True, "e-stop journal unreadable"
        if rec is None:
            return False, ""
        return bool(rec.get("engaged", True)), str(rec.get("reason", ""))

    def _save_estop(self) -> None:
        self.store.put(ESTOP_RECORD, {"engaged": self.core.estopped, "reason": self.core.estop_reason,
                                      "at": time.time()})

    # -- inputs -------------------------------------------------------------------------------------------
    def now(self) -> float:
        if self.clock == "base":
            return self.core.base_time if self.core.base_time is not None else 0.0
        return time.monotonic()

    def send(self, out: Output, stamp: float, scan_seq: int) -> None:
        if self.hardware is not None:
            self.hardware.command(out.linear, out.angular)
        else:
            self.pub_base.put(BaseCommand(stamp=max(0.0, stamp), linear=out.linear, angular=out.angular,
                                          scan_seq=scan_seq, reason=out.reason))
        if out.reason in ("watchdog", "estop"):
            self.node.log.warning("base stopped: %s", out.reason)

    def on_cmd_vel(self, cmd: VelocityCommand) -> None:
        out = self.core.command(self.now(), cmd.stamp, cmd.linear, cmd.angular, cmd.scan_seq)
        if out is not None:
            self.send(out, cmd.stamp, cmd.scan_seq)

    def on_scan(self, scan: LaserScan) -> None:
        pts = scan_points(scan.angles, scan.ranges, scan.range_min, scan.range_max,
                          scan.sensor_pose.as_tuple())
        if self.clock == "base":             # lockstep: the command that answers it is judged on it
            self.core.hold_scan(self.now(), scan.seq, pts)
            return
        out = self.core.scan(self.now(), pts)
        if out is not None:
            self.send(out, scan.stamp, -1)

    def on_estop(self, msg: EStop) -> None:
        if not msg.engaged:
            self.node.log.warning("ignored a release on %s: releases come on %s", keys.ESTOP, keys.ESTOP_RELEASE)
            return
        out = self.core.engage(msg.reason)
        self._save_estop()
        self.node.log.warning("estop ENGAGED%s", f": {msg.reason}" if msg.reason else "")
        self.send(out, msg.stamp, -1)
        self.publish_status()

    def on_estop_release(self, msg: EStop) -> None:
        if msg.engaged:
            self.on_estop(msg)
            return
        if self.core.release():
            self._save_estop()
            self.node.log.warning("estop released%s", f": {msg.reason}" if msg.reason else "")
        self.publish_status()

    def check_watchdog(self) -> None:
        stop = self.core.tick(time.monotonic())
        if stop is not None:
            self.send(stop, self.core.base_time or 0.0, -1)

    def publish_status(self) -> None:
        c = self.core
        mon = c.monitor
        self.pub_status.put(MotorBridgeStatus(
            stamp=max(0.0, c.base_time or 0.0), estopped=c.estopped, estop_reason=c.estop_reason,
            last_reason=c.last_output.reason, watchdog_trips=c.watchdog_trips, dropped=dict(c.dropped),
            monitor=mon.last.action if mon else "disabled", monitor_scale=mon.last.scale if mon else 1.0,
            monitor_actions=dict(mon.actions) if mon else {}))

    def publish_odom(self, stamp: float, pose: tuple[float, float, float], v: float, w: float) -> None:
        self.core.base_report(stamp)
        self.pub_odom.put(Odometry(stamp=stamp, seq=self.odom_seq, pose=Pose(x=pose[0], y=pose[1], yaw=pose[2]),
                                   linear=v, angular=w))
        self.odom_seq += 1
        if self.clock == "base":
            stop = self.core.tick(stamp)
            if stop is not None:
                self.send(stop, stamp, -1)

    def on_sim_clock(self, msg: SimClock) -> None:
        """A lockstep simulator's wall pace is not its time: a watchdog on the receive clock trips whenever
        the pipeline is slow and judges commands against whichever scan came last. Said once."""
        if msg.lockstep and not self._clock_warned:
            self._clock_warned = True
            self.node.log.warning("the simulator runs lockstep but the watchdog is on the receive clock: "
                                  "pass --watchdog-clock base (zenav up does) for a deterministic run")

    def on_base_state(self, st: BaseState) -> None:
        self.publish_odom(st.stamp, st.pose.as_tuple(), st.linear, st.angular)

    def poll_hardware(self) -> None:
        for stamp, pose, v, w in self.hardware.poll(time.monotonic()):
            self.publish_odom(stamp, pose, v, w)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("motor_bridge", "cmd_vel to the base with limits, watchdog, collision monitor and "
                                            "e-stop; odom back.")
    parser.add_argument("--backend", choices=("sim", "p2os"), help="override motor_bridge.backend")
    parser.add_argument("--port", help="p2os: pyserial URL of the robot (/dev/ttyUSB0, socket://host:8101)")
    parser.add_argument("--baudrate", type=int, default=9600, help="p2os serial speed (default 9600)")
    parser.add_argument("--watchdog-clock", choices=("receive", "base"), default="receive",
                        help="receive: this process's monotonic clock (default; realtime and hardware); "
                             "base: the base's reported time (lockstep simulation)")

    def setup(node: Node, args) -> MotorBridgeService:
        return MotorBridgeService(node, args.backend or node.config.motor_bridge.backend, args.port, args.baudrate,
                                  args.watchdog_clock)

    return run_service("motor_bridge", parser, setup, argv)

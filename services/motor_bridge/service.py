"""motor_bridge: ``cmd_vel`` -> the base, with limits, watchdog and e-stop; the base's odometry -> ``odom``.

Backends (``motor_bridge.backend`` in the config, or ``--backend``):
- ``sim``: publishes ``base/cmd`` for sensor_sim and turns its ``base/state`` into ``odom``.
- ``p2os``: drives a Pioneer (P2OS/ARCOS) over a serial port or TCP (``--port``, a pyserial URL).
"""

from __future__ import annotations

import time

from schemas import BaseCommand, BaseState, EStop, Odometry, Pose, VelocityCommand, keys
from services.runtime import Node, run_service, service_parser

from .core import MotorBridgeCore, Output

POLL_PERIOD = 0.02   # s between reads of a hardware backend


class MotorBridgeService:
    def __init__(self, node: Node, backend: str, port: str | None, baudrate: int):
        self.node = node
        cfg = node.config
        self.core = MotorBridgeCore(cfg.robot, cfg.motor_bridge)
        self.pub_odom = node.publisher(keys.ODOM, Odometry)
        self.odom_seq = 0
        self.last_scan_seq = -1
        self.hardware = None
        if backend == "sim":
            self.pub_base = node.publisher(keys.BASE_CMD, BaseCommand)
            node.subscribe(keys.BASE_STATE, BaseState, self.on_base_state)
        else:
            if not port:
                raise SystemExit("motor_bridge: --port URL is required with the p2os backend")
            from .p2os import P2OSBackend

            self.hardware = P2OSBackend(port, baudrate=baudrate, log=node.log)
            self.hardware.begin()
            node.every(POLL_PERIOD, self.poll_hardware)
        node.subscribe(keys.CMD_VEL, VelocityCommand, self.on_cmd_vel)
        node.subscribe(keys.ESTOP, EStop, self.on_estop)
        node.log.info("backend %s%s, watchdog %.2fs", backend, f" on {port}" if port else "",
                      cfg.motor_bridge.watchdog)

    def close(self) -> None:
        if self.hardware is not None:
            self.hardware.close()

    def send(self, out: Output, stamp: float, scan_seq: int) -> None:
        if self.hardware is not None:
            self.hardware.command(out.linear, out.angular)
        else:
            self.pub_base.put(BaseCommand(stamp=stamp, linear=out.linear, angular=out.angular,
                                          scan_seq=scan_seq, reason=out.reason))
        if out.reason in ("watchdog", "estop"):
            self.node.log.warning("base stopped: %s", out.reason)

    def on_cmd_vel(self, cmd: VelocityCommand) -> None:
        out = self.core.command(cmd.stamp, cmd.linear, cmd.angular)
        self.send(out, cmd.stamp, cmd.scan_seq)

    def on_estop(self, msg: EStop) -> None:
        out = self.core.set_estop(msg.engaged, msg.reason)
        self.node.log.warning("estop %s%s", "ENGAGED" if msg.engaged else "released",
                              f": {msg.reason}" if msg.reason else "")
        if out is not None:
            self.send(out, msg.stamp, -1)

    def publish_odom(self, stamp: float, pose: tuple[float, float, float], v: float, w: float) -> None:
        self.pub_odom.put(Odometry(stamp=stamp, seq=self.odom_seq, pose=Pose(x=pose[0], y=pose[1], yaw=pose[2]),
                                   linear=v, angular=w))
        self.odom_seq += 1
        stop = self.core.base_time(stamp)
        if stop is not None:
            self.send(stop, stamp, -1)

    def on_base_state(self, st: BaseState) -> None:
        self.publish_odom(st.stamp, st.pose.as_tuple(), st.linear, st.angular)

    def poll_hardware(self) -> None:
        for stamp, pose, v, w in self.hardware.poll(time.monotonic()):
            self.publish_odom(stamp, pose, v, w)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("motor_bridge", "cmd_vel to the base with limits, watchdog and e-stop; odom back.")
    parser.add_argument("--backend", choices=("sim", "p2os"), help="override motor_bridge.backend")
    parser.add_argument("--port", help="p2os: pyserial URL of the robot (/dev/ttyUSB0, socket://host:8101)")
    parser.add_argument("--baudrate", type=int, default=9600, help="p2os serial speed (default 9600)")

    def setup(node: Node, args) -> MotorBridgeService:
        return MotorBridgeService(node, args.backend or node.config.motor_bridge.backend, args.port, args.baudrate)

    return run_service("motor_bridge", parser, setup, argv)

"""sensor_sim: the simulated laser, virtual base and ground truth, on Zenoh.

Publishes ``scan``, ``base/state``, ``pose`` (by ``sim.pose_source``: the truth, a noisy late localizer,
the odometry from the start pose, or nothing), ``sim/truth`` (always the truth), ``sim/clock`` and
``sim/world``; takes ``base/cmd`` and ``sim/control``. ``core.py`` says what each model adds.

- realtime: a wall-clock timer advances the world at ``sim.physics_rate`` and a scan goes out every
  laser period.
- lockstep: scan k goes out, and the world advances one laser period only when the ``base/cmd`` whose
  ``scan_seq`` is k arrives, or after ``sim.lockstep_timeout`` wall seconds (counted in ``sim/clock``).
  The simulator holds at t = 0 until ``sim/control`` says start (``zenav up`` sends it once the goal is
  planned), or at once with ``--autostart``.
"""

from __future__ import annotations

import time

from schemas import (BaseCommand, BaseState, LaserScan, Pose, Pose2D, SimClock, SimControl, SimTruth,
                     SimWorld, keys)
from services.runtime import Node, run_service, service_parser
from navlib import scenario as scenario_mod

from .base_guard import BaseWatchdog, clamp_command
from .core import Simulation

PAUSED_REPUBLISH = 0.2   # wall s between state messages while held at t = 0 (so late joiners see a pose)


class SensorSimService:
    def __init__(self, node: Node, scenario: scenario_mod.Scenario, lockstep: bool, autostart: bool):
        self.node = node
        self.sim = Simulation(scenario, node.config)
        self.lockstep = lockstep
        self.running = not lockstep or autostart
        self.period = self.sim.laser.period
        self.timeouts = 0
        self.awaiting_seq: int | None = None
        self.in_outage = False
        self.awaiting_since = 0.0
        self.next_scan_time = self.sim.time
        self.last_pose: Pose2D | None = None
        self.base_watchdog = BaseWatchdog(node.config.sim.base_watchdog)
        self.pub_scan = node.publisher(keys.SCAN, LaserScan)
        self.pub_state = node.publisher(keys.BASE_STATE, BaseState)
        self.pub_pose = node.publisher(keys.POSE, Pose2D)
        self.pub_truth = node.publisher(keys.SIM_TRUTH, SimTruth)
        self.pub_clock = node.publisher(keys.SIM_CLOCK, SimClock)
        self.pub_world = node.publisher(keys.SIM_WORLD, SimWorld)
        self.world_msg = SimWorld(name=scenario.name, boxes=self.sim.world.boxes, circles=self.sim.world.circles,
                                  start=Pose(x=scenario.robot.start[0], y=scenario.robot.start[1],
                                             yaw=scenario.robot.start[2]),
                                  goal=Pose(x=scenario.goal.pose[0], y=scenario.goal.pose[1],
                                            yaw=scenario.goal.pose[2]))
        node.subscribe(keys.BASE_CMD, BaseCommand, self.on_base_cmd)
        node.subscribe(keys.SIM_CONTROL, SimControl, self.on_control)
        node.queryable(keys.SIM_WORLD, None, lambda _req: self.world_msg)
        self.pub_world.put(self.world_msg)
        self.publish_state()
        self.publish_truth()
        if lockstep:
            node.every(0.05, self.check_lockstep)
            node.every(PAUSED_REPUBLISH, self.republish_while_paused)
            if self.running:
                self.publish_scan()
        else:
            node.every(self.sim.substep, self.tick_realtime)
        sc = node.config.sim
        node.log.info("scenario %s, %s, laser %s (%d beams, %.0f ms), robot %s, conditions %s (base %s, "
                      "odometry %s, laser model %s), pose from %s", scenario.name,
                      "lockstep" if lockstep else "realtime", scenario.laser.profile, self.sim.laser.beams,
                      self.period * 1e3, node.config.robot.profile, sc.conditions, sc.base.enabled,
                      sc.odometry.enabled, sc.laser.enabled, sc.pose_source)

    def close(self) -> None:
        self.sim.close()

    # -- publishing ---------------------------------------------------------------------------------------
    def publish_state(self) -> None:
        """What the pipeline reads before each scan: the base's state (odometry) and the pose source's."""
        sim, t = self.sim, self.sim.time
        seq = sim.step_count
        v, w = sim.velocity
        x, y, yaw = sim.odom_pose()
        self.pub_state.put(BaseState(stamp=t, seq=seq, pose=Pose(x=x, y=y, yaw=yaw), linear=v, angular=w,
                                     bumped=sim.bumped))
        poses = sim.pose_messages()
        for stamp, (px, py, pyaw) in poses:
            self.last_pose = Pose2D(stamp=stamp, seq=seq, pose=Pose(x=px, y=py, yaw=pyaw))
            self.pub_pose.put(self.last_pose)
        if not poses and sim.step_count == 0 and self.last_pose is not None:
            # Still at the start (held, or the start's own state): again for late joiners, as the rest.
            self.pub_pose.put(self.last_pose)

    def publish_truth(self) -> None:
        """What only observers read (the launcher, a viewer): the ground truth and the clock."""
        sim, t = self.sim, self.sim.time
        seq = sim.step_count
        v, w = sim.velocity
        mx, my, myaw = sim.pose
        self.pub_truth.put(SimTruth(stamp=t, seq=seq, pose=Pose(x=mx, y=my, yaw=myaw), linear=v, angular=w,
                                    step=seq, in_collision=sim.in_collision, collisions=sim.collisions,
                                    clearance=max(0.0, sim.clearance), lockstep_timeouts=self.timeouts,
                                    scan_seq=sim.scan_seq - 1,
                                    obstacles=sim.moving_obstacles().astype("float32") if sim.movers else None))
        self.pub_clock.put(SimClock(stamp=t, seq=seq, step=seq, lockstep=self.lockstep, timeouts=self.timeouts))

    def publish_scan(self) -> bool:
        """Sweep and publish a scan; False (nothing sent) during a configured scan outage."""
        if self.sim.scan_outage():
            if not self.in_outage:
                self.node.log.warning("scan outage from t=%.2f (sim.scan_outages)", self.sim.time)
            self.in_outage = True
            return False
        if self.in_outage:
            self.node.log.warning("scan outage over at t=%.2f", self.sim.time)
            self.in_outage = False
        data = self.sim.scan()
        laser = self.sim.laser
        self.pub_scan.put(LaserScan(stamp=data.stamp, seq=data.seq, angle_min=laser.angle_min,
                                    angle_increment=laser.angle_increment, range_min=laser.range_min,
                                    range_max=laser.range_max, ranges=data.ranges, scan_time=laser.period))
        if self.lockstep:
            self.awaiting_seq = data.seq
            self.awaiting_since = time.monotonic()
        return True

    # -- inputs -------------------------------------------------------------------------------------------
    def on_base_cmd(self, cmd: BaseCommand) -> None:
        self.sim.command(*clamp_command(cmd.linear, cmd.angular, self.node.config.robot))
        self.base_watchdog.fed(self.sim.time)
        if self.lockstep and self.running and cmd.scan_seq >= 0 and cmd.scan_seq == self.awaiting_seq:
            self.step_lockstep()

    def on_control(self, ctl: SimControl) -> None:
        if ctl.command == "start" and not self.running:
            self.running = True
            self.node.log.info("started at t=%.2f", self.sim.time)
            if self.lockstep and self.awaiting_seq is None:
                # The state at t = 0 once more: a service that subscribed after the last paused
                # republish would otherwise hold scan 0 waiting for a pose and stall lockstep.
                self.publish_state()
                self.publish_scan()
                self.publish_truth()
        elif ctl.command == "pause" and self.running:
            self.running = False
            self.node.log.info("paused at t=%.2f", self.sim.time)

    # -- stepping -----------------------------------------------------------------------------------------
    def guard_base(self) -> None:
        """The base's own watchdog, before each advance: no base/cmd for too long, the base stops."""
        if self.base_watchdog.expired(self.sim.time):
            self.sim.command(0.0, 0.0)
            self.node.log.warning("no base/cmd for %.2fs (sim time): base stopped by its own watchdog (%d)",
                                  self.base_watchdog.timeout, self.base_watchdog.trips)

    def step_lockstep(self) -> None:
        self.awaiting_seq = None
        while True:
            self.guard_base()
            self.sim.advance(self.period)
            self.publish_state()
            # The scan before the truth and the clock: the pipeline waits on it, only observers on them.
            sent = self.publish_scan()
            self.publish_truth()
            if sent:
                return
            # No scan to answer (an outage): the world goes on, the base on its own watchdog.

    def check_lockstep(self) -> None:
        if (self.running and self.awaiting_seq is not None
                and time.monotonic() - self.awaiting_since > self.node.config.sim.lockstep_timeout):
            self.timeouts += 1
            self.node.log.warning("no base/cmd answered scan %d within %.1fs; stepping anyway (%d timeouts)",
                                  self.awaiting_seq, self.node.config.sim.lockstep_timeout, self.timeouts)
            self.step_lockstep()

    def republish_while_paused(self) -> None:
        if not self.running:
            self.publish_state()
            self.publish_truth()
            self.pub_world.put(self.world_msg)

    def tick_realtime(self) -> None:
        self.guard_base()
        self.sim.advance(self.sim.substep)
        self.publish_state()
        if self.sim.time + 1e-9 >= self.next_scan_time:
            self.next_scan_time += self.period
            self.publish_scan()
        self.publish_truth()


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("sensor_sim", "Simulated laser, differential base and ground truth (pybullet).")
    parser.add_argument("--scenario", default="default", help="built-in scenario name or YAML file (default: default)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="advance only when the pipeline answers each scan")
    mode.add_argument("--realtime", action="store_true", help="advance at wall-clock rate (default)")
    parser.add_argument("--autostart", action="store_true", help="lockstep: start at once, not on sim/control")

    def setup(node: Node, args) -> SensorSimService:
        return SensorSimService(node, scenario_mod.load(args.scenario), args.lockstep, args.autostart)

    return run_service("sensor_sim", parser, setup, argv)

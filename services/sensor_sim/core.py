"""The simulator's core: a virtual differential base in a world, a laser, ground truth. No Zenoh, no clock.

Time only moves through ``advance(dt)``. The shell calls it from a wall-clock timer (realtime) or when
the command answering the last scan arrives (lockstep), so the same core gives both modes.

The base integrates on arcs in ``1 / physics_rate`` substeps. A substep that would put the robot into an
obstacle is not taken: the robot stops against it, ``bumped`` is set and the contact is counted once per
touch. What real hardware adds (``reality.py``, issue 10) is switched by ``sim.*.enabled``:

- ``sim.base``: the command acts after a latency, the wheels follow it with a first-order lag, the
  acceleration limits and a deadband (off: the commanded (v, w) is the motion, at once);
- ``sim.odometry``: odometry is what the wheel encoders say, with wrong radii and track and random slip
  (off: odometry is the truth in the odom frame, start pose = odom origin);
- ``sim.laser``: a scan is cast from the state ``latency`` ago (its stamp is that time), optionally in
  parts from the poses along the sweep, with the URG-04LX noise model (off: the scenario's noise);
- ``sim.pose_source``: what ``pose`` says (:meth:`Simulation.pose_messages`).

With the laser's latency on, the clock starts at that latency: the robot has stood at its start since
t = 0, so the first scan is a real measurement of it. Each model draws from its own seeded stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.runtime.config import NavConfig
from navlib.geometry import arc_step as integrate
from navlib.geometry import relative
from navlib.scenario import MovingObstacle, Scenario

from navlib.world import CONTACT_SKIP, World

from .reality import BaseDynamics, History, NoisyPose, WheelOdometry, odom_in_map, range_noise

SKEW_PARTS = 8          # a skewed sweep is cast in this many parts, each from the pose at its middle


@dataclass
class ScanData:
    stamp: float
    seq: int
    ranges: np.ndarray     # float32, NaN where nothing returned


class MoverTrack:
    """Where a moving obstacle is at time t: waypoint legs at its speed, pauses, loop or back and forth."""

    def __init__(self, spec: MovingObstacle):
        pts = [np.asarray(p, dtype=np.float64) for p in spec.waypoints]
        order = list(range(len(pts)))
        if spec.loop:
            order.append(0)
        else:
            order += list(range(len(pts) - 2, -1, -1))
        pause_at = {p.at: p.duration for p in spec.pauses}
        # Timeline of legs (t0, t1, p0, p1); a pause is a leg that does not move.
        self.legs: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        t = 0.0
        if spec.start_delay > 0:
            self.legs.append((t, t + spec.start_delay, pts[0], pts[0]))
            t += spec.start_delay
        self.cycle_start = t
        for a, b in zip(order, order[1:]):
            if a in pause_at:
                self.legs.append((t, t + pause_at[a], pts[a], pts[a]))
                t += pause_at[a]
            d = float(np.hypot(*(pts[b] - pts[a])))
            if d > 0:
                self.legs.append((t, t + d / spec.speed, pts[a], pts[b]))
                t += d / spec.speed
        self.cycle = t - self.cycle_start
        self.radius = spec.radius
        self.yield_distance = spec.yield_distance
        self.clock = 0.0          # the person's own time along its track (stands still while yielding)

    def step(self, h: float, robot_xy: tuple[float, float], robot_radius: float) -> None:
        """Walk on by ``h`` seconds unless that step would come within the yield distance of the robot
        while heading toward it."""
        if self.yield_distance > 0:
            here, there = self.position(self.clock), self.position(self.clock + h)
            to_robot = np.asarray(robot_xy) - here
            gap = float(np.hypot(*(np.asarray(robot_xy) - there))) - self.radius - robot_radius
            if gap < self.yield_distance and float(np.dot(there - here, to_robot)) > 0:
                return
        self.clock += h

    def position(self, t: float) -> np.ndarray:
        if t >= self.cycle_start and self.cycle > 0:
            t = self.cycle_start + (t - self.cycle_start) % self.cycle
        for t0, t1, p0, p1 in self.legs:
            if t <= t1:
                f = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
                return p0 + min(max(f, 0.0), 1.0) * (p1 - p0)
        return self.legs[-1][3]


class Simulation:
    def __init__(self, scenario: Scenario, config: NavConfig, world: World | None = None):
        self.scenario = scenario
        self.config = config
        self.world = world or World(scenario, config.robot.radius, config.robot.footprint or None)
        self.laser = scenario.laser.model
        self.rng = np.random.default_rng(scenario.seed)
        sim = config.sim
        # One stream per model (seed, k): switching one model on or off leaves the others' draws alone.
        self.base = BaseDynamics(sim.base, config.robot)
        self.odometry = WheelOdometry(sim.odometry, config.robot, np.random.default_rng([scenario.seed, 1]))
        self.laser_rng = np.random.default_rng([scenario.seed, 2])
        self.noisy_pose = NoisyPose(sim.pose, np.random.default_rng([scenario.seed, 3]))
        self.laser_latency = sim.laser_latency
        self.history = History(self.laser_latency + sim.laser.sweep_time + 0.5)
        self.time = self.laser_latency
        self.step_count = 0
        self.scan_seq = 0
        self.start = tuple(float(v) for v in scenario.robot.start)
        self.pose: tuple[float, float, float] = self.start  # type: ignore[assignment]
        self.cmd = (0.0, 0.0)
        self.velocity = (0.0, 0.0)       # what the base actually did in the last substep
        self.bumped = False
        self.in_collision = False
        self.collisions = 0
        self.min_clearance = math.inf
        self.substep = 1.0 / config.sim.physics_rate
        self.movers = [MoverTrack(m) for m in scenario.moving]
        self._place_movers()
        self.clearance = self._clearance()
        if self.clearance <= 0 or self.world.in_collision(self.pose):
            raise ValueError(f"scenario {scenario.name}: the robot's start {self.start} overlaps an obstacle")
        self.min_clearance = self.clearance
        self.history.add(0.0, self.pose, self.moving_obstacles())
        self.history.add(self.time, self.pose, self.moving_obstacles())
        if config.sim.pose_source == "noisy":
            # One localizer sample of the robot standing at its start, already delivered at t0, so the
            # first scan (stamp t0 - laser latency) has its pose. Only one: a service that joins while the
            # simulator holds at t0 sees the same pose as one that was there first (lockstep determinism).
            self.noisy_pose.sample(max(0.0, self.time - sim.pose.latency), self.pose)

    def close(self) -> None:
        self.world.close()

    # -- commands and time --------------------------------------------------------------------------------
    def command(self, linear: float, angular: float) -> None:
        self.cmd = (float(linear), float(angular))
        self.base.command(self.time, *self.cmd)

    def advance(self, dt: float) -> None:
        """Move simulated time forward by ``dt`` seconds in physics substeps."""
        steps = max(1, int(round(dt / self.substep)))
        h = dt / steps
        for _ in range(steps):
            self._substep(h)

    def moving_obstacles(self) -> np.ndarray:
        """Current circles (x, y, r) of the moving obstacles."""
        return np.array([(*m.position(m.clock), m.radius) for m in self.movers], dtype=np.float64).reshape(-1, 3)

    def _clearance(self) -> float:
        return self.world.clearance(self.pose, moving=self.moving_obstacles() if self.movers else None)

    def _place_movers(self) -> None:
        if self.movers:
            self.world.set_moving(self.moving_obstacles()[:, :2])

    def _substep(self, h: float) -> None:
        self.time += h
        for m in self.movers:
            m.step(h, self.pose[:2], self.world.robot_radius)
        self._place_movers()
        v, w = self.base.step(self.time, h)
        candidate = integrate(self.pose, v, w, h)
        # The exact clearance at the candidate pose first (numpy, ~20 us): farther than CONTACT_SKIP from
        # everything, Bullet's contact query (up to ms against a map's mesh) cannot find a contact.
        ahead = self.world.clearance(candidate, moving=self.moving_obstacles() if self.movers else None)
        if ahead <= CONTACT_SKIP and self.world.contact(candidate) <= 0.0:
            # Contact: the base does not move into the obstacle (a bumper stop). Count the touch once.
            if not self.in_collision:
                self.collisions += 1
            self.in_collision = True
            self.bumped = True
            self.velocity = (0.0, 0.0)
            self.base.stop()
            self.odometry.step(0.0, 0.0, h)
            self.clearance = min(0.0, self._clearance())
        else:
            self.pose = candidate
            self.velocity = (v, w)
            self.odometry.step(v, w, h)
            self.in_collision = False
            self.bumped = False
            self.clearance = ahead
        self.min_clearance = min(self.min_clearance, self.clearance)
        self.history.add(self.time, self.pose, self.moving_obstacles())
        if self.config.sim.pose_source == "noisy":
            self.noisy_pose.sample(self.time, self.pose)
        self.step_count += 1

    # -- sensing ------------------------------------------------------------------------------------------
    def odom_pose(self) -> tuple[float, float, float]:
        """What the base reports as odometry (odom frame: the start pose is the origin)."""
        if not self.config.sim.odometry.enabled:
            return relative(self.start, self.pose)
        return self.odometry.current

    def pose_messages(self) -> list[tuple[float, tuple[float, float, float]]]:
        """The (stamp, map-frame pose) messages ``pose`` carries now, by ``sim.pose_source``."""
        source = self.config.sim.pose_source
        if source == "truth":
            return [(self.time, self.pose)]
        if source == "odom":
            return [(self.time, odom_in_map(self.start, self.odom_pose()))]
        if source == "noisy":
            return self.noisy_pose.due(self.time)
        return []

    def _state_at(self, t: float) -> tuple[tuple[float, float, float], np.ndarray | None]:
        """The true pose at time ``t`` and where the moving obstacles were then (None: now, as placed)."""
        if t >= self.time - 1e-9:
            return self.pose, None
        _, pose, moving = self.history.at(t)
        return pose, (moving[:, :2] if self.movers else None)

    def _cast_at(self, times: list[float], parts: list[slice]) -> np.ndarray:
        """Cast the beams ``parts[j]`` from the true state at ``times[j]``, in one call."""
        states = [self._state_at(t) for t in times]
        return self.world.cast_sweep([p for p, _ in states], parts, self.laser, moving=[m for _, m in states])

    def scan_outage(self) -> bool:
        """True while the time is in one of ``sim.scan_outages``: no scan is delivered now."""
        t = self.time
        return any(start - 1e-9 <= t < start + length - 1e-9 for start, length in self.config.sim.scan_outages)

    def scan(self) -> ScanData:
        """One laser sweep, measured ``sim.laser.latency`` ago (its stamp), with its noise and dropouts."""
        lcfg = self.config.sim.laser
        if not lcfg.enabled:
            ranges = self.world.cast(self.pose, self.laser).astype(np.float64)
            lidar = self.scenario.laser
            if lidar.noise > 0:
                ranges = ranges + self.rng.normal(0.0, lidar.noise, len(ranges))
            if lidar.dropout > 0:
                ranges[self.rng.random(len(ranges)) < lidar.dropout] = np.nan
            stamp = self.time
        else:
            stamp = max(0.0, self.time - self.laser_latency)
            if lcfg.skew and lcfg.sweep_time > 0:
                n = self.laser.beams
                edges = np.linspace(0, n, SKEW_PARTS + 1).round().astype(int)
                pairs = list(zip(edges, edges[1:]))
                ranges = self._cast_at([min(self.time, stamp + lcfg.sweep_time * (a + b) / 2 / n) for a, b in pairs],
                                       [slice(a, b) for a, b in pairs]).astype(np.float64)
            else:
                ranges = self._cast_at([stamp], [slice(None)]).astype(np.float64)
            ranges = range_noise(ranges, lcfg, self.laser_rng)
        ranges[ranges < self.laser.range_min] = np.nan
        ranges[ranges >= self.laser.range_max] = np.inf
        data = ScanData(stamp, self.scan_seq, ranges.astype(np.float32))
        self.scan_seq += 1
        return data

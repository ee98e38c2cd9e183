"""The simulator's core: a virtual differential base in a world, a laser, ground truth. No Zenoh, no clock.

Time only moves through ``advance(dt)``. The shell calls it from a wall-clock timer (realtime) or when
the command answering the last scan arrives (lockstep), so the same core gives both modes.

The base applies the commanded (v, w) exactly (motor_bridge owns the acceleration limits) and integrates
on arcs in ``1 / physics_rate`` substeps. A substep that would put the robot into an obstacle is not
taken: the robot stops against it, ``bumped`` is set and the contact is counted once per touch.
Odometry is the base's own integration in the odom frame (start pose = odom origin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.runtime.config import NavConfig
from zenav.geometry import relative, wrap
from zenav.scenario import Scenario

from .world import World


@dataclass
class ScanData:
    stamp: float
    seq: int
    ranges: np.ndarray     # float32, NaN where nothing returned


def integrate(pose: tuple[float, float, float], v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion over dt (an arc; a straight line when w is 0)."""
    x, y, yaw = pose
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw)
    yaw2 = yaw + w * dt
    r = v / w
    return (x + r * (math.sin(yaw2) - math.sin(yaw)), y - r * (math.cos(yaw2) - math.cos(yaw)),
            float(wrap(yaw2)))


class Simulation:
    def __init__(self, scenario: Scenario, config: NavConfig, world: World | None = None):
        self.scenario = scenario
        self.config = config
        self.world = world or World(scenario, config.robot.radius)
        self.laser = scenario.laser.model
        self.rng = np.random.default_rng(scenario.seed)
        self.time = 0.0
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
        self.clearance = self.world.clearance(self.pose)
        if self.clearance <= 0:
            raise ValueError(f"scenario {scenario.name}: the robot's start {self.start} overlaps an obstacle")
        self.min_clearance = self.clearance

    def close(self) -> None:
        self.world.close()

    # -- commands and time --------------------------------------------------------------------------------
    def command(self, linear: float, angular: float) -> None:
        self.cmd = (float(linear), float(angular))

    def advance(self, dt: float) -> None:
        """Move simulated time forward by ``dt`` seconds in physics substeps."""
        steps = max(1, int(round(dt / self.substep)))
        h = dt / steps
        for _ in range(steps):
            self._substep(h)

    def _substep(self, h: float) -> None:
        v, w = self.cmd
        candidate = integrate(self.pose, v, w, h)
        clearance = self.world.clearance(candidate)
        if clearance <= 0.0:
            # Contact: the base does not move into the obstacle (a bumper stop). Count the touch once.
            if not self.in_collision:
                self.collisions += 1
            self.in_collision = True
            self.bumped = True
            self.velocity = (0.0, 0.0)
            self.clearance = min(0.0, clearance)
        else:
            self.pose = candidate
            self.velocity = (v, w)
            self.in_collision = False
            self.bumped = False
            self.clearance = clearance
        self.min_clearance = min(self.min_clearance, self.clearance)
        self.time += h
        self.step_count += 1

    # -- sensing ------------------------------------------------------------------------------------------
    def odom_pose(self) -> tuple[float, float, float]:
        return relative(self.start, self.pose)

    def scan(self) -> ScanData:
        """One laser sweep at the current time, with the scenario's noise and dropouts."""
        ranges = self.world.cast(self.pose, self.laser).astype(np.float64)
        lidar = self.scenario.laser
        if lidar.noise > 0:
            ranges = ranges + self.rng.normal(0.0, lidar.noise, len(ranges))
        if lidar.dropout > 0:
            ranges[self.rng.random(len(ranges)) < lidar.dropout] = np.nan
        ranges[ranges < self.laser.range_min] = np.nan
        ranges[ranges >= self.laser.range_max] = np.inf
        data = ScanData(self.time, self.scan_seq, ranges.astype(np.float32))
        self.scan_seq += 1
        return data

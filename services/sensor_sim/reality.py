"""What a real base, real wheels, a real laser and a real localizer add to the simulated motion (issue 10).

Pure (numpy, no Zenoh, no clock): each model is stepped by the simulator's own time and draws its
randomness from a generator it is handed, so a seeded lockstep run is repeated exactly. Every model is
off in the ``ideal`` conditions (``sim.*.enabled: false``) and then returns its input unchanged.

- :class:`BaseDynamics`: a command acts after ``latency``; each wheel's speed follows its target with a
  first-order lag of ``time_constant``, within the robot's acceleration limits, and a wheel asked for
  less than ``deadband`` does not turn. What it returns is what the wheels did.
- :class:`WheelOdometry`: the encoders of wheels whose true radii and track differ from the nominal
  ones by a fraction, plus random slip drawn per encoder report from the odometry motion model of
  Thrun, Burgard and Fox (*Probabilistic Robotics*, 2005, ch. 5.4, ``sample_motion_model_odometry``,
  alpha1..alpha4). With ``heading: imu`` the heading is an IMU's instead (true + per-run bias + noise),
  as on a base whose EKF fuses its IMU's yaw (the Jackal's robot_localization.yaml).
- :class:`NoisyPose`: truth plus a per-run bias and white noise, sampled at ``rate`` and delivered
  ``latency`` after its stamp (an external localizer).
- :class:`History`: the recent true poses and moving-obstacle positions by time, so a scan can be cast
  from the state it was measured in (latency, and motion skew within a sweep).
- :func:`range_noise`: the URG-04LX-style range noise, dropouts and no-echo returns.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from navlib.geometry import arc_step, compose, wrap
from services.runtime.config import RobotConfig, SimBaseConfig, SimLaserConfig, SimOdometryConfig, SimPoseConfig

Pose = tuple[float, float, float]


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class BaseDynamics:
    """Commanded (v, w) -> the (v, w) the wheels actually produce, one substep at a time."""

    def __init__(self, cfg: SimBaseConfig, robot: RobotConfig):
        self.cfg = cfg
        self.robot = robot
        self.half_track = robot.track / 2.0
        self.pending: deque[tuple[float, float, float]] = deque()   # (time it acts, v, w)
        self.target = (0.0, 0.0)          # the command the wheels are following now
        self.wheels = (0.0, 0.0)          # left, right ground speed, m/s

    def command(self, now: float, v: float, w: float) -> None:
        if not self.cfg.enabled:
            self.target = (v, w)
            return
        self.pending.append((now + self.cfg.latency, v, w))

    @property
    def velocity(self) -> tuple[float, float]:
        left, right = self.wheels
        return ((left + right) / 2.0, (right - left) / (2.0 * self.half_track))

    def step(self, now: float, h: float) -> tuple[float, float]:
        """Advance to ``now`` (the end of a substep of ``h`` s); the body velocity over the substep."""
        if not self.cfg.enabled:
            return self.target
        while self.pending and self.pending[0][0] <= now - h + 1e-9:     # acting from this substep's start
            _, v, w = self.pending.popleft()
            self.target = (v, w)
        v_t, w_t = self.target
        targets = (v_t - w_t * self.half_track, v_t + w_t * self.half_track)
        db = self.cfg.deadband
        targets = tuple(0.0 if abs(t) < db else t for t in targets)
        tau = self.cfg.time_constant
        # Exact first-order step over h (stable for any h): x += (target - x) (1 - e^{-h / tau}).
        k = 1.0 if tau <= 0 else 1.0 - math.exp(-h / tau)
        left, right = (x + (t - x) * k for x, t in zip(self.wheels, targets))
        if self.cfg.accel_limits:
            v0, w0 = self.velocity
            v1, w1 = (left + right) / 2.0, (right - left) / (2.0 * self.half_track)
            v1 = _clip(v1, v0 - self.robot.max_linear_accel * h, v0 + self.robot.max_linear_accel * h)
            w1 = _clip(w1, w0 - self.robot.max_angular_accel * h, w0 + self.robot.max_angular_accel * h)
            left, right = v1 - w1 * self.half_track, v1 + w1 * self.half_track
        self.wheels = (left, right)
        return self.velocity

    def stop(self) -> None:
        """The base hit something: the wheels stall (their speed is gone, the command stays)."""
        if self.cfg.enabled:
            self.wheels = (0.0, 0.0)


class WheelOdometry:
    """The odometry a base reports from its encoders, in the odom frame (start = origin)."""

    def __init__(self, cfg: SimOdometryConfig, robot: RobotConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.half_track = robot.track / 2.0
        self.true_half_track = self.half_track * (1.0 + cfg.track_error)
        self.pose: Pose = (0.0, 0.0, 0.0)        # at the last encoder report
        self.partial: Pose = (0.0, 0.0, 0.0)     # the increment since, in the frame of ``pose``
        self.since_report = 0.0
        self.imu = cfg.enabled and cfg.heading == "imu"
        self.true_yaw = 0.0                      # the true heading change since the start (imu only)
        self.imu_bias = cfg.imu_heading_bias * float(rng.standard_normal()) if self.imu else 0.0

    def step(self, v: float, w: float, h: float) -> None:
        """The base truly moved at (v, w) for ``h`` s; integrate what its encoders say."""
        self.true_yaw += w * h
        if self.cfg.enabled:
            # True wheel ground speeds -> encoder turns -> speeds at the nominal radii and track.
            left = (v - w * self.true_half_track) / (1.0 + self.cfg.left_radius_error)
            right = (v + w * self.true_half_track) / (1.0 + self.cfg.right_radius_error)
            v, w = (left + right) / 2.0, (right - left) / (2.0 * self.half_track)
        self.partial = arc_step(self.partial, v, w, h)
        self.since_report += h
        if not self.cfg.enabled or self.since_report + 1e-9 >= self.cfg.period:
            self._report()

    def _report(self) -> None:
        dx, dy, dth = self.partial
        if self.cfg.enabled and any(self.cfg.alpha):
            dx, dy, dth = self._slip(dx, dy, dth)
        if self.imu:
            # The wheels' displacement, turned by the fused heading; the heading itself is the IMU's.
            x, y, _ = compose(self.pose, (dx, dy, 0.0))
            noise = self.cfg.imu_heading_noise * float(self.rng.standard_normal())
            self.pose = (x, y, float(wrap(self.true_yaw + self.imu_bias + noise)))
        else:
            self.pose = compose(self.pose, (dx, dy, dth))
        self.partial = (0.0, 0.0, 0.0)
        self.since_report = 0.0

    def _slip(self, dx: float, dy: float, dth: float) -> Pose:
        """Probabilistic Robotics Table 5.6: the increment as rot1, trans, rot2, each perturbed with a
        variance of alpha-weighted squares of the motion."""
        a1, a2, a3, a4 = self.cfg.alpha
        trans = math.hypot(dx, dy)
        rot1 = math.atan2(dy, dx) if trans > 1e-9 else 0.0
        if trans > 1e-9 and abs(wrap(rot1)) > math.pi / 2:      # driving backwards: rot1 about the rear
            rot1, trans = float(wrap(rot1 + math.pi)), -trans
        rot2 = float(wrap(dth - rot1))
        n = self.rng.standard_normal(3)
        rot1_n = rot1 - n[0] * math.sqrt(a1 * rot1 ** 2 + a2 * trans ** 2)
        trans_n = trans - n[1] * math.sqrt(a3 * trans ** 2 + a4 * (rot1 ** 2 + rot2 ** 2))
        rot2_n = rot2 - n[2] * math.sqrt(a1 * rot2 ** 2 + a2 * trans ** 2)
        return (trans_n * math.cos(rot1_n), trans_n * math.sin(rot1_n), float(wrap(rot1_n + rot2_n)))

    @property
    def current(self) -> Pose:
        """The odometry now: the last report with the motion since (before its slip is drawn)."""
        return compose(self.pose, self.partial)


class NoisyPose:
    """An external localizer: truth + bias + noise, one sample per 1/rate s, out ``latency`` later."""

    def __init__(self, cfg: SimPoseConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        b = rng.standard_normal(3)
        self.bias = (cfg.bias_xy * b[0], cfg.bias_xy * b[1], cfg.bias_yaw * b[2])
        self.next_sample = 0.0
        self.queue: deque[tuple[float, Pose]] = deque()     # (stamp, pose), delivered at stamp + latency

    def sample(self, now: float, truth: Pose) -> None:
        """Offer the true pose at ``now`` (every substep); it is sampled at the localizer's rate."""
        if now + 1e-9 < self.next_sample:
            return
        self.next_sample += 1.0 / self.cfg.rate
        if self.next_sample <= now:
            self.next_sample = now + 1.0 / self.cfg.rate
        n = self.rng.standard_normal(3)
        pose = (truth[0] + self.bias[0] + self.cfg.noise_xy * n[0], truth[1] + self.bias[1] + self.cfg.noise_xy * n[1],
                float(wrap(truth[2] + self.bias[2] + self.cfg.noise_yaw * n[2])))
        self.queue.append((now, pose))

    def due(self, now: float) -> list[tuple[float, Pose]]:
        """The samples whose delivery time has come, oldest first."""
        out = []
        while self.queue and self.queue[0][0] + self.cfg.latency <= now + 1e-9:
            out.append(self.queue.popleft())
        return out


class History:
    """True states by time over the last ``horizon`` s: (time, pose, moving-obstacle circles)."""

    def __init__(self, horizon: float):
        self.horizon = horizon
        self.times: list[float] = []
        self.states: list[tuple[Pose, np.ndarray]] = []

    def add(self, t: float, pose: Pose, moving: np.ndarray) -> None:
        self.times.append(t)
        self.states.append((pose, moving))
        drop = bisect.bisect_left(self.times, t - self.horizon - 1e-9)
        if drop > 0:
            del self.times[:drop]
            del self.states[:drop]

    def at(self, t: float) -> tuple[float, Pose, np.ndarray]:
        """The latest state at or before ``t`` (the oldest kept if ``t`` is before it)."""
        i = max(0, bisect.bisect_right(self.times, t + 1e-9) - 1)
        return self.times[i], self.states[i][0], self.states[i][1]


def range_noise(ranges: np.ndarray, cfg: SimLaserConfig, rng: np.random.Generator) -> np.ndarray:
    """Gaussian range noise of sigma ``noise_floor`` below ``noise_knee`` and ``noise_fraction`` x range
    beyond it (the URG-04LX's accuracy figures), then dropouts (NaN) and no-echo returns (inf)."""
    r = np.asarray(ranges, dtype=np.float64).copy()
    finite = np.isfinite(r)
    sigma = np.where(r < cfg.noise_knee, cfg.noise_floor, cfg.noise_fraction * np.where(finite, r, 0.0))
    noise = rng.standard_normal(len(r))
    r[finite] += (sigma * noise)[finite]
    u = rng.random(len(r))
    r[u < cfg.dropout] = np.nan
    r[(u >= cfg.dropout) & (u < cfg.dropout + cfg.max_range_returns)] = np.inf
    return r


def odom_in_map(start: Pose, odom: Pose) -> Pose:
    """The ``odom`` pose source: the start pose (known in the map) composed with odometry."""
    return compose(start, odom)

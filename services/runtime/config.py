"""The one configuration every service reads: ``defaults.yaml`` beside this file, then a user file.

``defaults.yaml`` is the single place defaults live (with the reason for each); the models below only
give the fields their types and ranges, so a typo or a wrong unit in a user file is an error naming the
key, not a silently ignored setting.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

DEFAULTS_FILE = Path(__file__).with_name("defaults.yaml")
PROFILES_FILE = Path(__file__).with_name("profiles.yaml")

Pos = Field(gt=0, allow_inf_nan=False)
NonNeg = Field(ge=0, allow_inf_nan=False)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotConfig(_Section):
    diameter: float = Pos
    max_linear: float = Pos
    min_linear: float = Field(le=0, allow_inf_nan=False)
    max_angular: float = Pos
    max_linear_accel: float = Pos
    max_angular_accel: float = Pos
    # Footprint polygon in the base frame (x forward, y left), counter-clockwise, metres. Empty: the
    # circle of ``diameter``. Robot profiles (issue 10) fill it; every footprint test goes through
    # ``footprint_polygon()`` so a circle and a polygon are handled by the same code.
    footprint: list[tuple[float, float]] = []
    # Robot profile (issue 10): a named overlay of this section and of ``sim.base`` from
    # ``profiles.yaml`` beside this file (paper, pioneer3dx, jackal, turtlebot3, custom).
    profile: str = "paper"
    wheel_radius: float = Pos       # m, nominal (what odometry assumes)
    track: float = Pos              # m between the wheels' contact lines, nominal
    # deg of misalignment with the direction of travel a footprint is allowed in a passage (ours; see
    # ``lateral_radius``); no effect on a circle
    passage_heading: float = Field(ge=0, le=90, allow_inf_nan=False)

    @model_validator(mode="after")
    def _footprint_ok(self):
        if self.footprint and len(self.footprint) < 3:
            raise ValueError("robot.footprint needs at least 3 points (or none for a circle)")
        return self

    @property
    def radius(self) -> float:
        """Radius of the circumscribed circle (the circle itself when there is no polygon)."""
        if not self.footprint:
            return self.diameter / 2.0
        return float(max(math.hypot(x, y) for x, y in self.footprint))

    @property
    def inscribed_radius(self) -> float:
        """Distance from the base origin to the nearest footprint edge."""
        if not self.footprint:
            return self.diameter / 2.0
        pts = self.footprint + self.footprint[:1]
        best = math.inf
        for (ax, ay), (bx, by) in zip(pts, pts[1:]):
            dx, dy = bx - ax, by - ay
            t = max(0.0, min(1.0, -(ax * dx + ay * dy) / (dx * dx + dy * dy or 1.0)))
            best = min(best, math.hypot(ax + t * dx, ay + t * dy))
        return float(best)

    @property
    def lateral_radius(self) -> float:
        """Half the width the robot sweeps driving along a line while its heading stays within
        ``passage_heading`` of the line: the largest distance of a footprint vertex from the line over
        those headings (the circle's radius for a circle; never above the circumscribed radius). What a
        path must keep from every point: a passage narrower than twice this is too narrow for the robot,
        one wider is passable aligned with it even where it is narrower than the circumscribed circle.
        Turning on the spot needs the circumscribed radius, which the collision monitor checks."""
        if not self.footprint:
            return self.diameter / 2.0
        a = math.radians(self.passage_heading)
        # |y cos(t) - x sin(t)| over t in [-a, a] peaks at an end of the range (a sinusoid of t with at
        # most one peak per half turn) or at the sinusoid's own peak inside the range (then the radius)
        best = 0.0
        for x, y in self.footprint:
            r, phase = math.hypot(x, y), math.atan2(y, x)
            for t in (-a, a):
                best = max(best, abs(y * math.cos(t) - x * math.sin(t)))
            for peak in (phase - math.pi / 2, phase + math.pi / 2):
                peak = math.atan2(math.sin(peak), math.cos(peak))
                if -a <= peak <= a:
                    best = max(best, r)
        return float(min(best, self.radius))

    def footprint_polygon(self, segments: int = 16) -> list[tuple[float, float]]:
        """The footprint as a polygon; a circle becomes a regular ``segments``-gon around it."""
        if self.footprint:
            return list(self.footprint)
        r = self.diameter / 2.0 / math.cos(math.pi / segments)
        return [(r * math.cos(2 * math.pi * i / segments), r * math.sin(2 * math.pi * i / segments))
                for i in range(segments)]


class MotorBridgeConfig(_Section):
    watchdog: float = Pos
    backend: Literal["sim", "p2os"]
    max_command_age: float = Pos
    max_future: float = Pos
    check_period: float = Pos


class CollisionMonitorConfig(_Section):
    enabled: bool
    stop_distance: float = NonNeg
    slowdown_distance: float = NonNeg
    slowdown_speed: float = Pos
    time_before_collision: float = Pos
    min_points: int = Field(ge=1)
    scan_timeout: float = Pos


class LocalMapConfig(_Section):
    resolution: float = Pos
    size: float = Pos
    memory: float = Pos
    clear_margin: float = NonNeg
    clear_on_max_range: bool
    odom_wait: float = NonNeg
    max_stamp_lag: float = Pos
    max_stamp_lead: float = Pos


class BehaviorConfig(_Section):
    controller: Literal["kang2008", "dwa", "vff", "vfh", "eband"]
    lookahead: float = Pos
    front_trigger: float = Pos
    fstm_release: float = NonNeg
    front_width: float = Pos
    stop_distance: float = NonNeg
    slow_distance: float = Pos
    escape_front: float = Pos
    heading_gain: float = Pos
    turn_in_place: float = Pos
    k1: float = NonNeg
    k2: float = NonNeg
    k3: float = NonNeg
    cluster_distance: float = Pos
    gap_range: float = Pos
    histogram_bins: int = Field(ge=8)
    wide_gap: float = Pos
    safety_margin: float = NonNeg
    min_margin: float = NonNeg
    adjust_iterations: int = Field(ge=1)
    cfm_threshold: float = Pos
    cfm_passage: float = Pos
    cfm_lookahead: float = Pos
    cfm_release: float = NonNeg
    cfm_wall: float = NonNeg
    cfm_path_turn: float = Field(ge=0, le=90, allow_inf_nan=False)
    path_shift: float = NonNeg
    register_range: float = Pos
    hysteresis_cycles: int = Field(ge=1)
    replan_timeout: float = Pos
    wait_retry: float = Pos
    trigger_on_front: bool
    cfm_on_path: bool
    clearance_stop: float = NonNeg
    clearance_full: float = Pos
    clearance_speed: float = NonNeg
    reaction_time: float = NonNeg
    turn_check: float = Pos
    oscillation_switches: int = Field(ge=1)
    oscillation_window: float = Pos
    oscillation_factor: int = Field(ge=1)
    progress_time: float = Pos
    progress_distance: float = Pos
    loop_radius: float = Pos
    loop_travel: float = NonNeg
    backoff_distance: float = NonNeg
    backoff_speed: float = Pos
    recovery_turn_time: float = NonNeg
    recovery_turn_rate: float = Field(ge=0, le=1)

    @model_validator(mode="after")
    def _consistent(self):
        if self.clearance_stop >= self.clearance_full:
            raise ValueError(f"behavior.clearance_stop ({self.clearance_stop}) must be below "
                             f"behavior.clearance_full ({self.clearance_full})")
        if self.min_margin > self.safety_margin:
            raise ValueError(f"behavior.min_margin ({self.min_margin}) must not exceed "
                             f"behavior.safety_margin ({self.safety_margin})")
        if self.stop_distance >= self.slow_distance:
            raise ValueError(f"behavior.stop_distance ({self.stop_distance}) must be below "
                             f"behavior.slow_distance ({self.slow_distance})")
        return self


class DWAConfig(_Section):
    arc_length: float = Pos
    arc_step: float = Pos
    linear_samples: int = Field(ge=2)
    angular_samples: int = Field(ge=3)
    heading_weight: float = NonNeg
    dist_weight: float = NonNeg
    velocity_weight: float = NonNeg
    dist_margin: float = NonNeg
    dist_cap: float = Pos
    heading_time: float = Pos
    lookahead: float = Pos
    period: float = Pos
    max_period: float = Pos
    replan_period: float = Pos
    stuck_time: float = Pos
    register_range: float = Pos
    points_range: float = Pos
    min_linear: float = Field(le=0, allow_inf_nan=False)


class VFFConfig(_Section):
    cell: float = Pos
    window_cells: int = Field(ge=3)
    c_max: int = Field(ge=1)
    f_cr: float = Pos
    f_ct: float = Pos
    k_s: float = Pos
    lookahead: float = Pos
    points_range: float = Pos


class VFHConfig(_Section):
    sectors: int = Field(ge=8)
    window: float = Pos
    a: float = Field(gt=1, allow_inf_nan=False)
    safety: float = NonNeg
    tau_low: float = NonNeg
    tau_high: float = Pos
    s_max: int = Field(ge=2)
    mu1: float = NonNeg
    mu2: float = NonNeg
    mu3: float = NonNeg
    h_m: float = Pos
    blocked_turn: float = Field(ge=0, le=1)
    lookahead: float = Pos
    points_range: float = Pos

    @model_validator(mode="after")
    def _consistent(self):
        if self.tau_low > self.tau_high:
            raise ValueError(f"vfh.tau_low ({self.tau_low}) must not exceed vfh.tau_high ({self.tau_high})")
        return self


class EBandConfig(_Section):
    band_length: float = Pos
    rho_max: float = Pos
    rho_0: float = Pos
    rho_min: float = Pos
    k_c: float = NonNeg
    k_r: float = NonNeg
    step: float = Pos
    grad_step: float = Pos
    iterations: int = Field(ge=1)
    overlap: float = Field(gt=0, le=1)
    min_spacing: float = Pos
    max_spacing: float = Pos
    lookahead: float = Pos
    points_range: float = Pos
    broken_time: float = NonNeg
    replan_period: float = Pos
    register_range: float = Pos


class PlannerConfig(_Section):
    resolution: float = Pos
    inflation_margin: float = NonNeg
    cost_distance: float = NonNeg
    cost_weight: float = NonNeg
    replan_memory: float = Pos
    allow_unknown: bool
    landmarks: int = Field(ge=0)
    learn_from_laser: bool
    learned_memory: float = Pos
    learned_clear_margin: float = NonNeg
    learned_map_tolerance: float = NonNeg
    centre_margin: float = NonNeg


class SimBaseConfig(_Section):
    """The simulated base's dynamics (issue 10); ``enabled: false`` = the command is the motion."""
    enabled: bool
    latency: float = NonNeg          # s from a command reaching the base to the wheels acting on it
    time_constant: float = NonNeg    # s of the first-order wheel-speed response
    deadband: float = NonNeg         # m/s of wheel speed below which a wheel does not turn
    accel_limits: bool               # the wheels also obey robot.max_linear_accel / max_angular_accel


class SimOdometryConfig(_Section):
    """Wheel odometry with systematic and random errors (issue 10)."""
    enabled: bool
    period: float = Pos              # s between encoder reports (the random error is drawn per report)
    left_radius_error: float = Field(gt=-0.5, lt=0.5)    # fraction: true radius = nominal * (1 + e)
    right_radius_error: float = Field(gt=-0.5, lt=0.5)
    track_error: float = Field(gt=-0.5, lt=0.5)          # fraction: true track = nominal * (1 + e)
    alpha: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)   # Thrun et al. alpha1..alpha4
    # Where the odometry's heading comes from: the wheels (their difference, with the track error and the
    # slip above), or an IMU fused in (a robot_localization EKF trusting the IMU's yaw): the true heading
    # plus a per-run bias and white noise per report, the wheels giving only the distance travelled.
    heading: Literal["wheels", "imu"] = "wheels"
    imu_heading_bias: float = NonNeg     # rad, sigma of the per-run bias (imu only)
    imu_heading_noise: float = NonNeg    # rad, sigma per report (imu only)


class SimLaserConfig(_Section):
    """Laser timing and noise (issue 10); ``enabled: false`` = the scenario's noise and dropout only."""
    enabled: bool
    latency: float = NonNeg          # s from measurement (the stamp) to delivery
    noise_floor: float = NonNeg      # m range sigma below noise_knee
    noise_fraction: float = NonNeg   # range sigma as a fraction of the range beyond noise_knee
    noise_knee: float = NonNeg       # m
    dropout: float = Field(ge=0, lt=1)           # probability a beam returns nothing (NaN)
    max_range_returns: float = Field(ge=0, lt=1)  # probability a beam reads range_max (no echo)
    skew: bool                       # beams cast from the pose at their own time within the sweep
    sweep_time: float = NonNeg       # s from the first to the last beam (skew only)


class SimPoseConfig(_Section):
    """The ``noisy`` pose source: truth + a per-run bias + white noise, at a rate, delivered late."""
    rate: float = Pos                # Hz
    latency: float = NonNeg          # s
    bias_xy: float = NonNeg          # m, sigma of the per-run bias on x and y
    bias_yaw: float = NonNeg         # rad
    noise_xy: float = NonNeg         # m, sigma per sample
    noise_yaw: float = NonNeg        # rad


class SimConfig(_Section):
    physics_rate: float = Pos
    lockstep_timeout: float = Pos
    # Named set of conditions (issue 10): an overlay from ``profiles.yaml`` (ideal, realistic).
    conditions: str = "ideal"
    # Where ``pose`` comes from: truth (motion capture), noisy (an external localizer), odom (no map:
    # start pose + odometry), none (publish no pose: a localizer service provides it).
    pose_source: Literal["truth", "noisy", "odom", "none"] = "truth"
    base: SimBaseConfig
    odometry: SimOdometryConfig
    laser: SimLaserConfig
    pose: SimPoseConfig
    base_watchdog: float = Pos
    # Fault injection: sim-time windows [start, length] (s) in which no scan is delivered (a USB hiccup, a
    # laser driver restarting) while the world goes on; tests/faults/test_scan_outage.py.
    scan_outages: list[tuple[float, Annotated[float, Field(gt=0)]]] = []

    @model_validator(mode="after")
    def _pose_in_time(self):
        # The behavior waits for the pose at a scan's stamp; in lockstep the simulator does not advance
        # until that scan is answered, so the pose for that stamp must already be out when the scan is.
        lag = self.pose.latency + 1.0 / self.pose.rate
        if self.pose_source == "noisy" and lag > self.laser_latency + 1e-9:
            raise ValueError(f"sim.pose.latency + 1/sim.pose.rate ({lag:.3f} s) must not exceed the laser's "
                             f"latency ({self.laser_latency:.3f} s): the pose at a scan's stamp must be out "
                             "when the scan is")
        return self

    @property
    def laser_latency(self) -> float:
        return self.laser.latency if self.laser.enabled else 0.0


class Ros2Frames(_Section):
    map: str = Field(min_length=1)
    odom: str = Field(min_length=1)
    base: str = Field(min_length=1)
    laser: str = Field(min_length=1)


class Ros2Publish(_Section):
    """zenav -> ROS topic per stream ("" = off)."""
    scan: str
    odom: str
    local_map: str
    plan: str
    tf: str
    footprint: str
    behavior: str
    cmd_vel: str


class Ros2Subscribe(_Section):
    """ROS -> zenav topic per stream ("" = off). No cmd_vel field, on purpose (extra keys are errors)."""
    goal: str
    initialpose: str
    scan: str
    odom: str


class Ros2BridgeConfig(_Section):
    domain_id: int = Field(ge=0, le=232)
    namespace: str
    node_name: str = Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*$")
    stamps: Literal["wall", "source"]
    cmd_vel_stamped: bool
    goal_tolerance: float = Pos
    latched_period: float = Pos
    plain_keys: bool
    plain_prefix: str = Field(pattern=r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")
    frames: Ros2Frames
    laser_pose: tuple[float, float, float]   # x, y, yaw of a ROS laser in base_link (no TF lookup here)
    publish: Ros2Publish
    subscribe: Ros2Subscribe

    @model_validator(mode="after")
    def _no_loops(self):
        pub = {v.strip("/") for v in self.publish.model_dump().values() if v}
        for name, topic in self.subscribe.model_dump().items():
            if topic and topic.strip("/") in pub:
                raise ValueError(f"ros2_bridge: {topic} is both published and subscribed "
                                 f"(subscribe.{name}); the bridge would hear itself")
        return self


class LocalizerConfig(_Section):
    min_particles: int = Field(ge=1)
    max_particles: int = Field(ge=1)
    global_particles: int = Field(ge=1)
    kld_err: float = Pos
    kld_z: float = Pos
    bin_xy: float = Pos
    bin_yaw: float = Pos
    resample_neff: float = Field(ge=0, le=1)
    update_min_d: float = NonNeg
    update_min_a: float = NonNeg
    alpha1: float = NonNeg
    alpha2: float = NonNeg
    alpha3: float = NonNeg
    alpha4: float = NonNeg
    max_beams: int = Field(ge=1)
    min_beams: int = Field(ge=1)
    z_hit: float = Field(ge=0, le=1)
    z_rand: float = Field(gt=0, le=1)
    sigma_hit: float = Pos
    likelihood_max_dist: float = Pos
    likelihood_gain: float = Pos
    global_likelihood_gain: float = Pos
    global_search: bool
    global_search_step: float = Pos
    global_search_headings: int = Field(ge=1)
    global_search_sigma: float = Pos
    global_search_clearance: float = NonNeg
    do_beamskip: bool
    beam_skip_distance: float = Pos
    beam_skip_threshold: float = Field(ge=0, le=1)
    beam_skip_error_threshold: float = Field(ge=0, le=1)
    recovery: bool
    alpha_slow: float = Field(gt=0, lt=1)
    alpha_fast: float = Field(gt=0, lt=1)
    init_std_xy: float = NonNeg
    init_std_yaw: float = NonNeg
    cluster_xy: float = Pos
    cluster_yaw: float = Pos
    match_distance: float = Pos
    lost_match: float = Field(ge=0, le=1)
    lost_time: float = NonNeg
    lost_std_xy: float = Pos
    lost_std_yaw: float = Pos
    lost_clear_time: float = NonNeg
    converged_std_xy: float = Pos
    converged_time: float = NonNeg
    odom_jump: float = Pos
    odom_wait: float = NonNeg
    map_resolution: float = Pos
    learn_unknown: bool
    learn_hits: int = Field(ge=1)
    learn_std_xy: float = Pos
    learn_std_yaw: float = Pos

    @model_validator(mode="after")
    def _consistent(self):
        if self.min_particles > self.max_particles:
            raise ValueError(f"localizer.min_particles ({self.min_particles}) exceeds "
                             f"localizer.max_particles ({self.max_particles})")
        if self.alpha_slow >= self.alpha_fast:
            raise ValueError(f"localizer.alpha_slow ({self.alpha_slow}) must be below "
                             f"localizer.alpha_fast ({self.alpha_fast})")
        return self


class NavConfig(_Section):
    robot: RobotConfig
    motor_bridge: MotorBridgeConfig
    collision_monitor: CollisionMonitorConfig
    local_map: LocalMapConfig
    behavior: BehaviorConfig
    dwa: DWAConfig
    vff: VFFConfig
    vfh: VFHConfig
    eband: EBandConfig
    planner: PlannerConfig
    sim: SimConfig
    ros2_bridge: Ros2BridgeConfig
    localizer: LocalizerConfig


class ConfigError(ValueError):
    pass


def _merge(base: dict, over: dict, where: str = "") -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = _merge(base[key], value, f"{where}{key}.")
        else:
            out[key] = value
    return out


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as exc:
        raise ConfigError(f"config {path}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"config {path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: top level must be a mapping of sections")
    return data


def parse_override(text: str) -> dict:
    """``behavior.k1=2.0`` -> ``{"behavior": {"k1": 2.0}}`` (the value is read as YAML)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected SECTION.KEY=VALUE")
    dotted, raw = text.split("=", 1)
    value: Any = yaml.safe_load(raw)
    for part in reversed(dotted.strip().split(".")):
        value = {part: value}
    return value


def overlays() -> dict:
    """``profiles.yaml``: ``robot_profiles`` and ``conditions``, each a name -> config overlay."""
    return _read_yaml(PROFILES_FILE)


def _named(data: dict, section: str, key: str, table: dict, what: str) -> dict:
    name = (data.get(section) or {}).get(key)
    if name is None:
        return {}
    if name not in table:
        raise ConfigError(f"{section}.{key}: unknown {what} {name!r} (known: {', '.join(table)})")
    return table[name] or {}


def load_config(path: str | os.PathLike | None = None, overrides: list[str] | tuple[str, ...] = ()) -> NavConfig:
    defaults = _read_yaml(DEFAULTS_FILE)
    source = str(DEFAULTS_FILE)
    path = path or os.environ.get("ZENAV_CONFIG") or None
    user: dict = {}
    if path:
        user = _read_yaml(Path(path))
        source = str(path)
    for item in overrides:
        user = _merge(user, parse_override(item))
    # The robot profile and the conditions are named in the merged result; their overlays go between the
    # defaults and the user's keys: defaults -> profile -> conditions -> file -> --set.
    named = _merge(defaults, user)
    table = overlays()
    data = _merge(defaults, _named(named, "robot", "profile", table.get("robot_profiles", {}), "robot profile"))
    data = _merge(data, _named(named, "sim", "conditions", table.get("conditions", {}), "set of conditions"))
    data = _merge(data, user)
    try:
        return NavConfig.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"config {source}: {where}: {first['msg']}") from None


def config_as_dict(cfg: NavConfig) -> dict:
    return cfg.model_dump()

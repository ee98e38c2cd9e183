"""Message contracts: one pydantic v2 model per message, encoded as a msgpack map.

Every message carries ``v`` (schema version), ``stamp`` (float seconds: sim time in simulation, host time
on hardware), ``seq`` and ``frame``. Units are SI, angles radians, counter-clockwise positive.
``decode`` raises ``MessageError`` for any bad input: not msgpack, wrong type or length, NaN where not
allowed, unknown fields, or a version mismatch.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Annotated, Any, ClassVar, Literal, Self

import msgpack
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .arrays import Array

SCHEMA_VERSION = 1

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0.0)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0.0)]

Points2 = Annotated[np.ndarray, Array("<f4", (None, 2))]   # N x 2 float32 points
Poses3 = Annotated[np.ndarray, Array("<f8", (None, 3))]    # N x 3 float64 (x, y, yaw)
Ranges = Annotated[np.ndarray, Array("<f4", (None,), finite=False)]  # NaN/inf = no return


class MessageError(ValueError):
    """Raised by ``decode`` for any payload that is not a valid message of the expected type."""


class Message(BaseModel):
    """Base of all messages: header fields, strict validation, msgpack codec."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, arbitrary_types_allowed=True)

    #: the frame a message of this type is in unless the producer says otherwise
    default_frame: ClassVar[str] = ""

    v: Literal[1] = SCHEMA_VERSION
    stamp: NonNegative = 0.0
    seq: Annotated[int, Field(ge=0)] = 0
    frame: str = ""

    def model_post_init(self, __context: Any) -> None:
        if not self.frame and self.default_frame:
            object.__setattr__(self, "frame", self.default_frame)

    def encode(self) -> bytes:
        return msgpack.packb(self.model_dump(mode="python"), use_bin_type=True)

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Self:
        try:
            data = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
        except Exception as exc:  # msgpack raises several types; all mean "not a message"
            raise MessageError(f"{cls.__name__}: payload is not msgpack ({exc.__class__.__name__})") from None
        if not isinstance(data, dict):
            raise MessageError(f"{cls.__name__}: payload is a {type(data).__name__}, not a map")
        if data.get("v", SCHEMA_VERSION) != SCHEMA_VERSION:
            raise MessageError(f"{cls.__name__}: schema version {data.get('v')!r}, "
                               f"this build speaks {SCHEMA_VERSION}")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first.get("loc", ())) or "message"
            raise MessageError(f"{cls.__name__}: {where}: {first.get('msg')} "
                               f"({exc.error_count()} error(s))") from None
        except (ValueError, TypeError) as exc:
            raise MessageError(f"{cls.__name__}: {exc}") from None


class Pose(BaseModel):
    """A 2-D pose (x, y, yaw) used inside messages."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)
    x: Finite = 0.0
    y: Finite = 0.0
    yaw: Finite = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


# --- sensing -----------------------------------------------------------------------------------------
class LaserScan(Message):
    """One sweep of a planar laser. ``ranges[i]`` is at ``angle_min + i * angle_increment`` in the laser
    frame; NaN, inf, values below ``range_min`` or at/above ``range_max`` are "no obstacle seen"."""

    default_frame: ClassVar[str] = "laser"
    angle_min: Finite
    angle_increment: Positive
    range_min: NonNegative
    range_max: Positive
    ranges: Ranges
    intensities: Annotated[np.ndarray, Array("<f4", (None,), finite=False)] | None = None
    scan_time: NonNegative = 0.1          # seconds per sweep
    sensor_pose: Pose = Pose()            # the laser's pose in the base frame

    @field_validator("intensities")
    @classmethod
    def _same_length(cls, v, info):
        ranges = info.data.get("ranges")
        if v is not None and ranges is not None and len(v) != len(ranges):
            raise ValueError("intensities and ranges differ in length")
        return v

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges), dtype=np.float64)


class Odometry(Message):
    """Dead-reckoned pose of the base in the odom frame, with its measured velocities."""

    default_frame: ClassVar[str] = "odom"
    pose: Pose
    linear: Finite = 0.0               # m/s  (named so: ``v`` is the schema version)
    angular: Finite = 0.0              # rad/s


class Pose2D(Message):
    """A pose in the map frame (localization; the simulator publishes ground truth).

    ``covariance`` (x, y, yaw; m^2, m rad, rad^2) comes from the localizer; ground truth has none."""

    default_frame: ClassVar[str] = "map"
    pose: Pose
    covariance: Annotated[np.ndarray, Array("<f8", (3, 3))] | None = None


class InitialPose(Message):
    """(Re)initialize the localizer, like RViz's 2D Pose Estimate: particles around ``pose`` with the given
    standard deviations (0 = the localizer's defaults), or spread over the free space (``global_localization``)."""

    default_frame: ClassVar[str] = "map"
    pose: Pose = Pose()
    std_xy: NonNegative = 0.0          # m
    std_yaw: NonNegative = 0.0         # rad
    global_localization: bool = False


class MapOdom(Message):
    """The map -> odom correction: the pose of the odom frame in the map frame (ROS's map->odom tf).
    A map-frame pose is ``compose(transform, odometry pose)``."""

    default_frame: ClassVar[str] = "map"
    child_frame: str = "odom"
    transform: Pose


class LocalizerState(str, Enum):
    INITIALIZING = "initializing"      # no initial pose yet
    TRACKING = "tracking"              # a confident estimate
    GLOBAL = "global"                  # global localization still searching
    LOST = "lost"                      # the spread or the scan match says the estimate is not to be trusted


class LocalizerStatus(Message):
    """The localizer's health, once per scan: what ``nav/status`` should report when it is lost."""

    default_frame: ClassVar[str] = "map"
    state: Annotated[LocalizerState, Field(strict=False)]
    particles: Annotated[int, Field(ge=0)] = 0
    std_xy: NonNegative = 0.0          # m, the estimate's larger position standard deviation
    std_yaw: NonNegative = 0.0         # rad
    match: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.0   # beams ending on the map
    beams_used: Annotated[int, Field(ge=0)] = 0
    beams_skipped: Annotated[int, Field(ge=0)] = 0
    updated: bool = False              # the filter ran on this scan (else odometry carried the pose)
    learned_cells: Annotated[int, Field(ge=0)] = 0   # the map's unknown cells taken as obstacles so far
    message: str = ""


class LocalGrid(Message):
    """The egocentric local grid map (Tables 1-2): occupied points in the base frame of ``origin``.

    ``origin`` is the odom pose the map was made at; ``scan_seq`` is the seq of the scan it answers
    (lockstep uses it). ``ages`` is the time since each point was last seen by the laser. ``linear`` and
    ``angular`` are the base's measured speeds at ``stamp`` (odometry's), None where no odometry came:
    a behavior that knows how fast the base really goes checks what it sweeps while it gets to a command."""

    default_frame: ClassVar[str] = "base"
    origin: Pose
    resolution: Positive
    size: Positive                      # side of the square window, metres
    points: Points2
    ages: Annotated[np.ndarray, Array("<f4", (None,))] | None = None
    scan_seq: Annotated[int, Field(ge=-1)] = -1
    linear: Finite | None = None        # m/s
    angular: Finite | None = None       # rad/s

    @field_validator("ages")
    @classmethod
    def _ages_match(cls, v, info):
        pts = info.data.get("points")
        if v is not None and pts is not None and len(v) != len(pts):
            raise ValueError("ages and points differ in length")
        return v


# --- navigation ----------------------------------------------------------------------------------------
class Goal(Message):
    default_frame: ClassVar[str] = "map"
    pose: Pose
    tolerance: Positive = 0.3
    id: str = ""
    use_yaw: bool = False               # whether the goal's yaw must be reached too


class PathReason(str, Enum):
    GOAL = "goal"            # planned for a new goal
    REPLAN = "replan"        # planned again around registered obstacles (PRM)
    NO_PATH = "no_path"      # nothing connects start and goal
    ERROR = "error"          # request invalid (goal off the map, in an obstacle, ...)
    CANCELLED = "cancelled"


class Path(Message):
    default_frame: ClassVar[str] = "map"
    poses: Poses3
    goal_id: str = ""
    reason: Annotated[PathReason, Field(strict=False)] = PathReason.GOAL
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.reason in (PathReason.GOAL, PathReason.REPLAN) and len(self.poses) > 0


class ReplanRequest(Message):
    """PRM's query: register ``obstacles`` (map frame) as walls and plan from ``start`` to the goal."""

    default_frame: ClassVar[str] = "map"
    start: Pose
    goal: Pose | None = None           # None: the goal the planner is working on
    goal_id: str = ""
    obstacles: Points2


class ReplanReply(Message):
    default_frame: ClassVar[str] = "map"
    path: Path
    registered: Annotated[int, Field(ge=0)] = 0     # obstacle cells added to the replan layer
    plan_time: NonNegative = 0.0                    # seconds spent searching


class VelocityCommand(Message):
    default_frame: ClassVar[str] = "base"
    linear: Finite                     # m/s  (named so: ``v`` is the schema version)
    angular: Finite                    # rad/s
    source: str = ""                   # behavior module that produced it
    scan_seq: Annotated[int, Field(ge=-1)] = -1


class BaseCommand(Message):
    default_frame: ClassVar[str] = "base"
    linear: Finite                     # m/s  (named so: ``v`` is the schema version)
    angular: Finite                    # rad/s
    scan_seq: Annotated[int, Field(ge=-1)] = -1
    reason: str = ""                   # "cmd", "watchdog", "estop", "limit"


class BaseState(Message):
    """What the base reports: its integrated wheel odometry and measured velocities."""

    default_frame: ClassVar[str] = "odom"
    pose: Pose
    linear: Finite = 0.0               # m/s  (named so: ``v`` is the schema version)
    angular: Finite = 0.0              # rad/s
    bumped: bool = False


# Enum fields are validated with strict=False (and only those): on the wire they are plain strings.
class Module(str, Enum):
    IDLE = "IDLE"
    GTM = "GTM"      # goal tracking
    FSTM = "FSTM"    # free space tracking
    CFM = "CFM"      # contour following
    PRM = "PRM"      # path replanning
    WM = "WM"        # waiting
    DWA = "DWA"      # the baseline controller, when selected
    VFF = "VFF"      # the Virtual Force Field baseline (Borenstein and Koren 1989)
    VFH = "VFH"      # the VFH+ baseline (Ulrich and Borenstein 1998)
    EBAND = "EBAND"  # the elastic band baseline (Quinlan and Khatib 1993)


class BehaviorState(Message):
    default_frame: ClassVar[str] = "base"
    module: Annotated[Module, Field(strict=False)]
    previous: Annotated[Module, Field(strict=False)] = Module.IDLE
    event: str = ""                    # E1..E5 of Fig. 2, or "" when unchanged
    reason: str = ""
    subgoal: Pose | None = None        # the module's (sub)goal, base frame
    gaps: Annotated[np.ndarray, Array("<f4", (None, 3))] | None = None  # candidate gaps (x, y, theta)
    path: Points2 | None = None        # the module's local path (FSTM's adjusted path), base frame
    front_distance: NonNegative = 0.0
    linear: Finite = 0.0               # m/s  (named so: ``v`` is the schema version)
    angular: Finite = 0.0              # rad/s
    scan_seq: Annotated[int, Field(ge=-1)] = -1


class NavState(str, Enum):
    IDLE = "idle"
    ACTIVE = "active"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    WAITING = "waiting"


class NavStatus(Message):
    """Where navigation stands. ``localization`` is the localizer's latest state (None: no localizer
    heard from, as with a pose from motion capture or the simulator); when it is ``lost`` the message
    says so first: the plan and GTM steer on a pose that is not to be trusted."""

    default_frame: ClassVar[str] = "map"
    state: Annotated[NavState, Field(strict=False)]
    goal_id: str = ""
    distance_left: NonNegative = 0.0
    message: str = ""
    localization: Annotated[LocalizerState, Field(strict=False)] | None = None


class EStop(Message):
    engaged: bool
    reason: str = ""


class MotorBridgeStatus(Message):
    """What motor_bridge did to the commands it was given (published on change and every 0.5 s)."""

    estopped: bool = False
    estop_reason: str = ""
    last_reason: str = ""              # reason of the last base command ("cmd", "watchdog", "estop", ...)
    watchdog_trips: Annotated[int, Field(ge=0)] = 0
    dropped: dict[str, Annotated[int, Field(ge=0)]] = {}    # commands not forwarded, by why
    monitor: str = ""                  # collision monitor's last action ("none", "slowdown", "stop", ...)
    monitor_scale: NonNegative = 1.0   # factor it applied to the last command
    monitor_actions: dict[str, Annotated[int, Field(ge=0)]] = {}


# --- simulator -----------------------------------------------------------------------------------------
class SimClock(Message):
    step: Annotated[int, Field(ge=0)] = 0
    lockstep: bool = False
    timeouts: Annotated[int, Field(ge=0)] = 0


class SimTruth(Message):
    """Ground truth for judging a run (never used by the navigation itself)."""

    default_frame: ClassVar[str] = "map"
    pose: Pose
    linear: Finite = 0.0               # m/s  (named so: ``v`` is the schema version)
    angular: Finite = 0.0              # rad/s
    step: Annotated[int, Field(ge=0)] = 0
    in_collision: bool = False
    collisions: Annotated[int, Field(ge=0)] = 0
    clearance: NonNegative = 0.0      # distance from the robot's edge to the nearest obstacle (capped)
    obstacles: Annotated[np.ndarray, Array("<f4", (None, 3))] | None = None  # moving circles (x, y, r)
    lockstep_timeouts: Annotated[int, Field(ge=0)] = 0
    scan_seq: Annotated[int, Field(ge=-1)] = -1   # the newest scan taken at or before this step (-1: none)


class SimWorld(Message):
    """The static world, for viewers and plots: boxes (cx, cy, sx, sy, yaw) and circles (x, y, r)."""

    default_frame: ClassVar[str] = "map"
    name: str = ""
    boxes: Annotated[np.ndarray, Array("<f4", (None, 5))]
    circles: Annotated[np.ndarray, Array("<f4", (None, 3))]
    start: Pose
    goal: Pose


class SimControl(Message):
    command: Literal["start", "pause"]


#: message type carried by each key suffix (``zenav echo`` and the garbage tests use it)
MESSAGE_FOR_KEY: dict[str, type[Message]] = {
    "scan": LaserScan,
    "odom": Odometry,
    "pose": Pose2D,
    "local_map": LocalGrid,
    "goal": Goal,
    "plan": Path,
    "cmd_vel": VelocityCommand,
    "estop": EStop,
    "estop/release": EStop,
    "motor_bridge/status": MotorBridgeStatus,
    "behavior/state": BehaviorState,
    "nav/status": NavStatus,
    "base/cmd": BaseCommand,
    "base/state": BaseState,
    "sim/clock": SimClock,
    "sim/truth": SimTruth,
    "sim/world": SimWorld,
    "sim/control": SimControl,
    "initialpose": InitialPose,
    "map_odom": MapOdom,
    "localizer/status": LocalizerStatus,
}

ALL_MESSAGES: tuple[type[Message], ...] = (
    LaserScan, Odometry, Pose2D, LocalGrid, Goal, Path, ReplanRequest, ReplanReply, VelocityCommand,
    BaseCommand, BaseState, BehaviorState, NavStatus, EStop, MotorBridgeStatus, SimClock, SimTruth, SimWorld, SimControl,
    InitialPose, MapOdom, LocalizerStatus,
)


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))

"""zenav messages <-> ROS 2 messages, through rosbags' type store (no zenoh, no clock, no CDR of our own).

``ToRos`` turns the stack's messages into the ROS messages a ROS user expects (LaserScan, Odometry, an
OccupancyGrid of the local map, Path, the TF tree map -> odom -> base_link -> laser, the footprint, the
active behavior, base/cmd as Twist or TwistStamped). ``Inbound`` checks and decodes what ROS sends
(RViz's goal and pose estimate, a ROS laser driver's scans, a ROS base's odometry) and counts every sample
it drops, by reason, instead of raising. The recorder and the Foxglove viewer use ``ToRos`` too, so the
bag, the live view and the bridge show the same thing.

The type hashes (RIHS01) come from rosbags' Jazzy store; Kilted and Lyrical have the same hashes for
every type used here (tests/test_ros2_rmw.py checks).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from schemas import (BaseCommand, BehaviorState, Goal, InitialPose, LaserScan, LocalGrid, Message, Odometry,
                     Path, Pose, Pose2D, keys)
from services.runtime.config import RobotConfig, Ros2BridgeConfig

from . import rmw

#: every ROS type the bridge, the recorder and the viewer speak, by the stream that carries it
ROS_TYPES: dict[str, str] = {
    "scan": "sensor_msgs/msg/LaserScan",
    "odom": "nav_msgs/msg/Odometry",
    "local_map": "nav_msgs/msg/OccupancyGrid",
    "plan": "nav_msgs/msg/Path",
    "tf": "tf2_msgs/msg/TFMessage",
    "footprint": "geometry_msgs/msg/PolygonStamped",
    "behavior": "std_msgs/msg/String",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "cmd_vel_stamped": "geometry_msgs/msg/TwistStamped",
    "goal": "geometry_msgs/msg/PoseStamped",
    "initialpose": "geometry_msgs/msg/PoseWithCovarianceStamped",
}
#: streams whose last message a late joiner must get (TRANSIENT_LOCAL, depth 1), like map_server's map
LATCHED = frozenset({"local_map", "footprint"})
#: our own messages in a bag: the msgpack payload as it travelled, under its zenav key
RAW_TYPE = "zenav_msgs/msg/Msgpack"
RAW_MSGDEF = "string key\nuint8[] data\n"
OCCUPIED, FREE = 100, 0


class BridgeError(ValueError):
    """A ROS message that cannot become a zenav message (the reason is what gets counted)."""


@lru_cache(maxsize=1)
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(RAW_MSGDEF, RAW_TYPE))
    return store


def rihs01(msgtype: str) -> str:
    return typestore().hash_rihs01(msgtype)


def msgdef(msgtype: str) -> str:
    """The concatenated .msg text (ROS 2 style) that MCAP and Foxglove want as the schema."""
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


def serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)


def qos_for(stream: str) -> rmw.Qos:
    """rmw_zenoh QoS of a stream: latched ones transient local depth 1; the rest reliable depth 10."""
    if stream in LATCHED:
        return rmw.Qos(durability=rmw.TRANSIENT_LOCAL, depth=1)
    return rmw.Qos(depth=10)


# --- small geometry -------------------------------------------------------------------------------------
def _t(name: str) -> Any:
    return typestore().types[name]


def ros_time(stamp: float) -> Any:
    sec = math.floor(stamp)
    nsec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
    return _t("builtin_interfaces/msg/Time")(sec=int(sec), nanosec=nsec)


def seconds(t: Any) -> float:
    return float(t.sec) + float(t.nanosec) * 1e-9


def header(stamp: float, frame: str) -> Any:
    return _t("std_msgs/msg/Header")(stamp=ros_time(stamp), frame_id=frame)


def quaternion(yaw: float) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def yaw_of(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def ros_pose(x: float, y: float, yaw: float) -> Any:
    return _t("geometry_msgs/msg/Pose")(position=_t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0),
                                         orientation=quaternion(yaw))


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """a (+) b: pose b given in frame a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(a[2] + b[2]),
                                                                             math.cos(a[2] + b[2])))


def inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])


def _transform(stamp: float, parent: str, child: str, p: tuple[float, float, float]) -> Any:
    return _t("geometry_msgs/msg/TransformStamped")(
        header=header(stamp, parent), child_frame_id=child,
        transform=_t("geometry_msgs/msg/Transform")(
            translation=_t("geometry_msgs/msg/Vector3")(x=float(p[0]), y=float(p[1]), z=0.0),
            rotation=quaternion(p[2])))


def _twist(linear: float, angular: float) -> Any:
    v3 = _t("geometry_msgs/msg/Vector3")
    return _t("geometry_msgs/msg/Twist")(linear=v3(x=float(linear), y=0.0, z=0.0),
                                          angular=v3(x=0.0, y=0.0, z=float(angular)))


def occupancy(points: np.ndarray, size: float, resolution: float) -> tuple[int, np.ndarray]:
    """Rasterise the local map's points (base frame of its origin, window centred on it) into a square
    row-major int8 grid, occupied 100, everything else 0 (the local map keeps obstacles, not free space)."""
    n = max(1, int(round(size / resolution)))
    data = np.full(n * n, FREE, dtype=np.int8)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts):
        ij = np.floor((pts + size / 2.0) / resolution).astype(np.int64)
        ok = (ij >= 0).all(axis=1) & (ij < n).all(axis=1)
        data[ij[ok, 1] * n + ij[ok, 0]] = OCCUPIED
    return n, data


# --- zenav -> ROS ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RosMessage:
    stream: str        # key of ROS_TYPES (and of Ros2Publish)
    msgtype: str
    msg: Any


class ToRos:
    """Converts zenav messages as they arrive. Keeps the last odom and map poses for the TF tree."""

    def __init__(self, cfg: Ros2BridgeConfig, robot: RobotConfig):
        self.cfg = cfg
        self.frames = cfg.frames
        self.footprint_xy = robot.footprint_polygon()
        self.odom_pose: tuple[float, float, float] | None = None

    def convert(self, suffix: str, msg: Message, stamp: float) -> list[RosMessage]:
        """The ROS messages for one zenav message on key ``suffix``, stamped ``stamp`` (s)."""
        fn = _CONVERTERS.get(suffix)
        return fn(self, msg, stamp) if fn else []

    def scan(self, m: LaserScan, stamp: float) -> list[RosMessage]:
        n = len(m.ranges)
        intens = m.intensities if m.intensities is not None else np.zeros(0, np.float32)
        ros = _t(ROS_TYPES["scan"])(
            header=header(stamp, self.frames.laser), angle_min=float(m.angle_min),
            angle_max=float(m.angle_min + (n - 1) * m.angle_increment), angle_increment=float(m.angle_increment),
            time_increment=float(m.scan_time / n) if n else 0.0, scan_time=float(m.scan_time),
            range_min=float(m.range_min), range_max=float(m.range_max),
            ranges=np.asarray(m.ranges, np.float32), intensities=np.asarray(intens, np.float32))
        laser = _transform(stamp, self.frames.base, self.frames.laser, m.sensor_pose.as_tuple())
        return [RosMessage("scan", ROS_TYPES["scan"], ros), self._tf([laser])]

    def odom(self, m: Odometry, stamp: float) -> list[RosMessage]:
        self.odom_pose = m.pose.as_tuple()
        cov = _t("geometry_msgs/msg/PoseWithCovariance")(pose=ros_pose(*self.odom_pose),
                                                         covariance=np.zeros(36, np.float64))
        tw = _t("geometry_msgs/msg/TwistWithCovariance")(twist=_twist(m.linear, m.angular),
                                                         covariance=np.zeros(36, np.float64))
        ros = _t(ROS_TYPES["odom"])(header=header(stamp, self.frames.odom), child_frame_id=self.frames.base,
                                   pose=cov, twist=tw)
        tf = _transform(stamp, self.frames.odom, self.frames.base, self.odom_pose)
        return [RosMessage("odom", ROS_TYPES["odom"], ros), self._tf([tf])]

    def pose(self, m: Pose2D, stamp: float) -> list[RosMessage]:
        """map -> odom from the map pose and the last odometry (identity odometry before any)."""
        map_t_odom = compose(m.pose.as_tuple(), inverse(self.odom_pose or (0.0, 0.0, 0.0)))
        return [self._tf([_transform(stamp, self.frames.map, self.frames.odom, map_t_odom)])]

    def local_map(self, m: LocalGrid, stamp: float) -> list[RosMessage]:
        n, data = occupancy(m.points, m.size, m.resolution)
        corner = compose(m.origin.as_tuple(), (-m.size / 2.0, -m.size / 2.0, 0.0))
        info = _t("nav_msgs/msg/MapMetaData")(map_load_time=ros_time(stamp), resolution=float(m.resolution),
                                              width=n, height=n, origin=ros_pose(*corner))
        ros = _t(ROS_TYPES["local_map"])(header=header(stamp, self.frames.odom), info=info, data=data)
        return [RosMessage("local_map", ROS_TYPES["local_map"], ros)]

    def plan(self, m: Path, stamp: float) -> list[RosMessage]:
        ps = _t("geometry_msgs/msg/PoseStamped")
        poses = [ps(header=header(stamp, self.frames.map), pose=ros_pose(*p)) for p in np.asarray(m.poses)]
        return [RosMessage("plan", ROS_TYPES["plan"],
                           _t(ROS_TYPES["plan"])(header=header(stamp, self.frames.map), poses=poses))]

    def behavior(self, m: BehaviorState, stamp: float) -> list[RosMessage]:
        text = m.module.value + (f": {m.reason}" if m.reason else "")
        return [RosMessage("behavior", ROS_TYPES["behavior"], _t(ROS_TYPES["behavior"])(data=text))]

    def cmd_vel(self, m: BaseCommand, stamp: float) -> list[RosMessage]:
        tw = _twist(m.linear, m.angular)
        if self.cfg.cmd_vel_stamped:
            t = ROS_TYPES["cmd_vel_stamped"]
            return [RosMessage("cmd_vel", t, _t(t)(header=header(stamp, self.frames.base), twist=tw))]
        return [RosMessage("cmd_vel", ROS_TYPES["cmd_vel"], tw)]

    def footprint(self, stamp: float) -> RosMessage:
        p32 = _t("geometry_msgs/msg/Point32")
        poly = _t("geometry_msgs/msg/Polygon")(points=[p32(x=float(x), y=float(y), z=0.0)
                                                       for x, y in self.footprint_xy])
        return RosMessage("footprint", ROS_TYPES["footprint"],
                          _t(ROS_TYPES["footprint"])(header=header(stamp, self.frames.base), polygon=poly))

    def _tf(self, transforms: list) -> RosMessage:
        return RosMessage("tf", ROS_TYPES["tf"], _t(ROS_TYPES["tf"])(transforms=transforms))


_CONVERTERS = {
    keys.SCAN: ToRos.scan, keys.ODOM: ToRos.odom, keys.POSE: ToRos.pose, keys.LOCAL_MAP: ToRos.local_map,
    keys.PLAN: ToRos.plan, keys.BEHAVIOR_STATE: ToRos.behavior, keys.BASE_CMD: ToRos.cmd_vel,
}
#: zenav key suffixes ToRos converts
CONVERTED_KEYS = tuple(_CONVERTERS)


# --- ROS -> zenav ---------------------------------------------------------------------------------------
def goal_from_ros(m: Any, cfg: Ros2BridgeConfig, seq: int) -> Goal:
    if m.header.frame_id.strip("/") not in ("", cfg.frames.map):
        raise BridgeError(f"frame {m.header.frame_id!r} is not {cfg.frames.map!r}")
    p = m.pose
    return Goal(stamp=max(0.0, seconds(m.header.stamp)), seq=seq,
                pose=Pose(x=float(p.position.x), y=float(p.position.y), yaw=yaw_of(p.orientation)),
                tolerance=cfg.goal_tolerance, id=f"ros2-goal-{seq}", use_yaw=False)


def initialpose_from_ros(m: Any, cfg: Ros2BridgeConfig, seq: int) -> InitialPose:
    if m.header.frame_id.strip("/") not in ("", cfg.frames.map):
        raise BridgeError(f"frame {m.header.frame_id!r} is not {cfg.frames.map!r}")
    p, cov = m.pose.pose, np.asarray(m.pose.covariance, np.float64)
    std = tuple(float(math.sqrt(max(0.0, c))) for c in (cov[0], cov[7], cov[35])) if len(cov) == 36 else (0.0,) * 3
    return InitialPose(stamp=max(0.0, seconds(m.header.stamp)), seq=seq,
                       pose=Pose(x=float(p.position.x), y=float(p.position.y), yaw=yaw_of(p.orientation)),
                       std_xy=math.hypot(std[0], std[1]) / math.sqrt(2.0), std_yaw=std[2])


def scan_from_ros(m: Any, cfg: Ros2BridgeConfig, seq: int) -> LaserScan:
    if m.angle_increment <= 0 or m.range_max <= 0:
        raise BridgeError("angle_increment and range_max must be positive")
    intens = np.asarray(m.intensities, np.float32)
    ranges = np.asarray(m.ranges, np.float32)
    return LaserScan(stamp=max(0.0, seconds(m.header.stamp)), seq=seq, frame=m.header.frame_id or "laser",
                     angle_min=float(m.angle_min), angle_increment=float(m.angle_increment),
                     range_min=max(0.0, float(m.range_min)), range_max=float(m.range_max), ranges=ranges,
                     intensities=intens if len(intens) == len(ranges) and len(intens) else None,
                     scan_time=max(0.0, float(m.scan_time)),
                     sensor_pose=Pose(x=cfg.laser_pose[0], y=cfg.laser_pose[1], yaw=cfg.laser_pose[2]))


def odom_from_ros(m: Any, cfg: Ros2BridgeConfig, seq: int) -> Odometry:
    p, tw = m.pose.pose, m.twist.twist
    return Odometry(stamp=max(0.0, seconds(m.header.stamp)), seq=seq,
                    pose=Pose(x=float(p.position.x), y=float(p.position.y), yaw=yaw_of(p.orientation)),
                    linear=float(tw.linear.x), angular=float(tw.angular.z))


@dataclass(frozen=True)
class InboundRoute:
    stream: str        # key of Ros2Subscribe
    msgtype: str
    suffix: str        # zenav key it is published on
    convert: Any


INBOUND: dict[str, InboundRoute] = {
    "goal": InboundRoute("goal", ROS_TYPES["goal"], keys.GOAL, goal_from_ros),
    "initialpose": InboundRoute("initialpose", ROS_TYPES["initialpose"], keys.INITIAL_POSE, initialpose_from_ros),
    "scan": InboundRoute("scan", ROS_TYPES["scan"], keys.SCAN, scan_from_ros),
    "odom": InboundRoute("odom", ROS_TYPES["odom"], keys.ODOM, odom_from_ros),
}


class Inbound:
    """Checks and decodes ROS samples as rmw_zenoh would, counting what it drops in ``dropped``:
    ``no_attachment`` (rmw_zenoh drops these too), ``bad_attachment``, ``wrong_key`` (another topic, type
    or RIHS01 hash than subscribed: a type mismatch), ``own`` (our own publication coming back),
    ``malformed`` (CDR that does not decode) and ``invalid`` (decodes but is no valid zenav message)."""

    def __init__(self, cfg: Ros2BridgeConfig, own_gids: set[bytes] | None = None):
        self.cfg = cfg
        self.own_gids = own_gids if own_gids is not None else set()
        self.dropped: Counter[str] = Counter()
        self.accepted: Counter[str] = Counter()
        self.last_error: str = ""

    def expected_key(self, stream: str, fq_topic: str) -> str:
        route = INBOUND[stream]
        return rmw.data_key(self.cfg.domain_id, fq_topic, route.msgtype, rihs01(route.msgtype))

    def accept(self, stream: str, key: str, expected_key: str, payload: bytes,
               attachment: bytes | None, require_attachment: bool = True) -> Message | None:
        """The zenav message for one sample, or None (counted) when it must be dropped."""
        route = INBOUND[stream]
        if key != expected_key:
            return self._drop("wrong_key", f"{key} is not {expected_key}")
        if require_attachment:
            try:
                att = rmw.parse_attachment(attachment)
            except rmw.RmwFormatError as exc:
                return self._drop("no_attachment" if attachment is None else "bad_attachment", str(exc))
            if att.gid in self.own_gids:
                return self._drop("own", "our own publication")
        try:
            ros = deserialize(payload, route.msgtype)
        except Exception as exc:  # rosbags raises several types for bad CDR; all mean "malformed"
            return self._drop("malformed", f"{type(exc).__name__}: {exc}")
        try:
            msg = route.convert(ros, self.cfg, self.accepted[stream])
        except (BridgeError, ValueError, TypeError, AttributeError) as exc:
            return self._drop("invalid", str(exc).splitlines()[0])
        self.accepted[stream] += 1
        return msg

    def _drop(self, reason: str, detail: str) -> None:
        self.dropped[reason] += 1
        self.last_error = f"{reason}: {detail}"
        return None

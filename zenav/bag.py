"""Record the stack to a rosbag2 directory (MCAP storage) and play one back: ``zenav record`` / ``zenav play``.

A recording holds two views of every message, both readable without zenav:

- the ROS view: ``/scan``, ``/odom``, ``/tf``, ``/local_map``, ``/plan``, ``/footprint``, ``/zenav/behavior``
  (``/cmd_vel`` when enabled) as the ROS types the bridge sends (``services/ros2_bridge/core.ToRos``), so
  Foxglove and ``ros2 bag play`` open it;
- our own: every message under the robot namespace as it travelled, msgpack bytes in a
  ``zenav_msgs/msg/Msgpack`` (``string key``, ``uint8[] data``) on ``/zenav/<key>``; the MCAP file carries its
  definition, so Foxglove shows it too. Replay uses these: they are exact.

Log times are the recorder's receive times (strictly increasing), so reading back gives arrival order;
header stamps are the messages' own stamps.

``replay`` feeds a recording's scans and odometry through the local_map and behavior cores offline, with
the same pairing the services use (``StampMatcher``), the goal and plan as they were recorded, and returns
the decisions. A ROS 2 bag with only LaserScan and Odometry works too: then odometry stands in for the map
pose, and the goal comes from ``/goal_pose`` (or ``goal=``). PRM's replanning queries have no planner
offline: they get "no path".
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from schemas import MESSAGE_FOR_KEY, Goal, Keys, LaserScan, LocalGrid, Message, MessageError, keys
from services.behavior.controller import CONTROLLERS
from services.local_map.core import LocalMapCore
from services.local_map.service import MAX_PENDING_SCANS, NO_ODOMETRY, make_grid, odom_state
from services.behavior.service import MAX_PENDING_GRIDS, POSE_WAIT, grid_velocity
from services.ros2_bridge import core as ros
from services.runtime.config import NavConfig
from services.runtime.sync import StampMatcher, interpolate_odom, interpolate_pose

RAW_PREFIX = "/zenav/"
#: ROS topic of each stream in a bag (the bridge's defaults; a stream the bridge turns off is still recorded)
BAG_TOPICS = {"scan": "/scan", "odom": "/odom", "local_map": "/local_map", "plan": "/plan", "tf": "/tf",
              "footprint": "/footprint", "behavior": "/zenav/behavior", "cmd_vel": "/cmd_vel"}


def _qos(latched: bool):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(sec=2147483647, nsec=4294967295)
    return [Qos(history=QosHistory.KEEP_LAST, depth=1 if latched else 10, reliability=QosReliability.RELIABLE,
                durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
                deadline=inf, lifespan=inf, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=inf,
                avoid_ros_namespace_conventions=False)]


def check_bag_path(path: Path) -> None:
    """Refuse a recording's folder before anything is started: one that exists (FileExistsError), or one
    named ``*.bag`` (ValueError: rosbags, and so ``zenav play``, read that name as a ROS 1 bag file)."""
    if path.exists():
        raise FileExistsError(f"{path} exists; a recording never overwrites one")
    if path.suffix == ".bag":
        raise ValueError(f"{path}: a rosbag2 folder named *.bag is read back as a ROS 1 bag; "
                         f"name it without the .bag suffix (e.g. {path.with_suffix('')})")


class BagWriter:
    """Writes zenav messages (key suffix + msgpack payload) into a rosbag2/MCAP directory. Thread-safe."""

    def __init__(self, path: str | Path, cfg: NavConfig, exclude: tuple[str, ...] = ()):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        check_bag_path(self.path)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self.to_ros = ros.ToRos(cfg.ros2_bridge, cfg.robot)
        self._conns: dict[str, object] = {}
        self._lock = threading.Lock()
        self._last_ns = 0
        self.counts: dict[str, int] = {}
        self.bad = 0
        self.late = 0                      # messages that arrived after close() (a subscriber's last ones)
        self._closed = False
        self._footprint = False
        self.exclude = set(exclude)        # key suffixes not recorded (to keep a bag small)

    def _conn(self, topic: str, msgtype: str, latched: bool = False):
        c = self._conns.get(topic)
        if c is None:
            c = self._writer.add_connection(topic, msgtype, typestore=ros.typestore(),
                                            offered_qos_profiles=_qos(latched))
            self._conns[topic] = c
        return c

    def _put(self, topic: str, msgtype: str, msg, t_ns: int, latched: bool = False) -> None:
        self._writer.write(self._conn(topic, msgtype, latched), t_ns, ros.serialize(msg, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write(self, suffix: str, payload: bytes, t_ns: int | None = None) -> bool:
        """Record one message; False (and counted in ``bad``) if it is no valid message of its key, False
        (counted in ``late``) once the bag is closed: a subscription's callback can still be running as
        the recording stops."""
        typ = MESSAGE_FOR_KEY.get(suffix)
        if typ is None or suffix in self.exclude:
            return False
        try:
            msg = typ.decode(payload)
        except MessageError:
            self.bad += 1
            return False
        with self._lock:
            if self._closed:
                self.late += 1
                return False
            t_ns = max(self._last_ns + 1, t_ns if t_ns is not None else time.time_ns())
            self._last_ns = t_ns
            raw = ros.typestore().types[ros.RAW_TYPE](key=suffix, data=np.frombuffer(payload, np.uint8))
            self._put(RAW_PREFIX + suffix, ros.RAW_TYPE, raw, t_ns)
            for r in self.to_ros.convert(suffix, msg, msg.stamp):
                self._put(BAG_TOPICS[r.stream], r.msgtype, r.msg, t_ns, r.stream in ros.LATCHED)
            if not self._footprint:
                self._footprint = True
                fp = self.to_ros.footprint(msg.stamp)
                self._put(BAG_TOPICS["footprint"], fp.msgtype, fp.msg, t_ns, True)
        return True

    def close(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.close()


class Recorder:
    """Subscribes to everything under the robot namespace on a Zenoh session and writes it to a bag."""

    def __init__(self, session, robot_keys: Keys, writer: BagWriter):
        self.writer = writer
        self.keys = robot_keys

        def on_sample(sample) -> None:
            suffix = robot_keys.suffix(str(sample.key_expr))
            if not suffix.startswith(keys.ALIVE):
                writer.write(suffix, sample.payload.to_bytes())

        self._sub = session.declare_subscriber(robot_keys.all, on_sample)

    def close(self) -> None:
        self._sub.undeclare()
        self.writer.close()


# --- reading -------------------------------------------------------------------------------------------
@dataclass
class BagContents:
    """The messages of a bag in arrival order: (log time ns, key suffix, zenav message)."""

    messages: list[tuple[int, str, Message]] = field(default_factory=list)
    source: dict[str, str] = field(default_factory=dict)   # suffix -> the topic it was read from

    def of(self, suffix: str) -> list[Message]:
        return [m for _, s, m in self.messages if s == suffix]


def read_bag(path: str | Path, cfg: NavConfig) -> BagContents:
    """zenav messages from our raw channels where present, else from ROS LaserScan / Odometry /
    PoseStamped topics (any rosbag2 bag, MCAP or SQLite)."""
    from rosbags.highlevel import AnyReader

    out = BagContents()
    with AnyReader([Path(path)], default_typestore=ros.typestore()) as reader:
        conns = reader.connections
        raw = {c.topic[len(RAW_PREFIX):] for c in conns if c.msgtype == ros.RAW_TYPE}
        by_type = {"sensor_msgs/msg/LaserScan": (keys.SCAN, ros.scan_from_ros),
                   "nav_msgs/msg/Odometry": (keys.ODOM, ros.odom_from_ros),
                   "geometry_msgs/msg/PoseStamped": (keys.GOAL, ros.goal_from_ros)}
        use = []
        for c in conns:
            if c.msgtype == ros.RAW_TYPE:
                use.append(c)
                out.source[c.topic[len(RAW_PREFIX):]] = c.topic
            elif c.msgtype in by_type and by_type[c.msgtype][0] not in raw and by_type[c.msgtype][0] not in out.source:
                use.append(c)
                out.source[by_type[c.msgtype][0]] = c.topic
        seqs: dict[str, int] = {}
        for c, t_ns, data in reader.messages(connections=use):
            if c.msgtype == ros.RAW_TYPE:
                suffix = c.topic[len(RAW_PREFIX):]
                typ = MESSAGE_FOR_KEY.get(suffix)
                if typ is None:
                    continue
                msg = typ.decode(bytes(reader.deserialize(data, c.msgtype).data))
            else:
                suffix, conv = by_type[c.msgtype]
                seqs[suffix] = seqs.get(suffix, -1) + 1
                try:
                    msg = conv(reader.deserialize(data, c.msgtype), cfg.ros2_bridge, seqs[suffix])
                except (ros.BridgeError, ValueError):
                    continue
            out.messages.append((t_ns, suffix, msg))
    return out


# --- offline replay ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Replayed:
    scan_seq: int
    stamp: float
    module: str
    linear: float
    angular: float


def replay(contents: BagContents, cfg: NavConfig, controller: str | None = None,
           goal: Goal | None = None) -> list[Replayed]:
    """Decisions of the local_map and behavior cores on a recording's scans, in order."""
    lm = LocalMapCore(cfg.local_map, cfg.robot)
    behavior = CONTROLLERS[controller or cfg.behavior.controller](cfg, lambda pose, obstacles: None)
    scans: StampMatcher = StampMatcher(cfg.local_map.odom_wait, MAX_PENDING_SCANS, interpolate=interpolate_odom,
                                       fallback=NO_ODOMETRY)
    grids: StampMatcher = StampMatcher(POSE_WAIT, MAX_PENDING_GRIDS, interpolate=interpolate_pose)
    have_pose = keys.POSE in contents.source
    current: dict[str, Goal | None] = {"goal": None}
    out: list[Replayed] = []

    def set_goal(g: Goal) -> None:
        current["goal"] = g
        behavior.set_goal(g.pose.as_tuple(), g.tolerance, g.id)

    def decide(grid: LocalGrid, pose) -> None:
        d = behavior.step(grid.stamp, pose, np.asarray(grid.points, dtype=np.float64), grid.resolution,
                          grid_velocity(grid))
        out.append(Replayed(grid.scan_seq, grid.stamp, d.module.value, d.linear, d.angular))

    def grid_for(scan: LaserScan, state) -> None:
        g = make_grid(lm, scan, state, cfg.local_map)
        for ready, p in grids.add_primary(g.stamp, g):
            decide(ready, p)

    if goal is not None:
        set_goal(goal)
    for _, suffix, msg in contents.messages:
        if suffix == keys.SCAN:
            for s, p in scans.add_primary(msg.stamp, msg):
                grid_for(s, p)
        elif suffix == keys.ODOM:
            for s, p in scans.add_secondary(msg.stamp, odom_state(msg)):
                grid_for(s, p)
            if not have_pose:
                for g, p in grids.add_secondary(msg.stamp, msg.pose.as_tuple()):
                    decide(g, p)
        elif suffix == keys.POSE:
            for g, p in grids.add_secondary(msg.stamp, msg.pose.as_tuple()):
                decide(g, p)
        elif suffix == keys.GOAL and goal is None:
            set_goal(msg)
        elif suffix == keys.PLAN:
            g = current["goal"]
            if g is not None and msg.goal_id == g.id and msg.ok:
                behavior.set_plan(np.array(msg.poses), msg.goal_id)
    return out


def recorded_decisions(contents: BagContents) -> list[Replayed]:
    return [Replayed(s.scan_seq, s.stamp, s.module.value, s.linear, s.angular)
            for s in contents.of(keys.BEHAVIOR_STATE)]


def compare(recorded: list[Replayed], replayed: list[Replayed]) -> tuple[int, list[str]]:
    """(decisions compared, differences): the last recorded decision per scan against the replayed one."""
    rec = {r.scan_seq: r for r in recorded if r.scan_seq >= 0}
    rep = {r.scan_seq: r for r in replayed if r.scan_seq >= 0}
    diffs = []
    for seq in sorted(rec):
        a, b = rec[seq], rep.get(seq)
        if b is None:
            diffs.append(f"scan {seq}: recorded {a.module}, no replayed decision")
        elif (a.module, a.linear, a.angular) != (b.module, b.linear, b.angular):
            diffs.append(f"scan {seq}: recorded {a.module} ({a.linear:.4f}, {a.angular:.4f}), "
                         f"replayed {b.module} ({b.linear:.4f}, {b.angular:.4f})")
    return len(rec), diffs


# --- live replay into a running stack ------------------------------------------------------------------
def feed(contents: BagContents, session, robot_keys: Keys, rate: float = 1.0,
         should_stop=lambda: False) -> int:
    """Publish the bag's scans and odometry on the stack's keys, paced by their log times / ``rate``
    (0 = as fast as possible). Returns the number of messages sent."""
    import zenoh

    pubs = {s: session.declare_publisher(robot_keys.key(s), congestion_control=zenoh.CongestionControl.BLOCK)
            for s in (keys.SCAN, keys.ODOM)}
    sent = 0
    try:
        t0_log, t0_wall = None, time.monotonic()
        for t_ns, suffix, msg in contents.messages:
            if suffix not in pubs or should_stop():
                continue
            if rate > 0:
                t0_log = t_ns if t0_log is None else t0_log
                delay = (t_ns - t0_log) * 1e-9 / rate - (time.monotonic() - t0_wall)
                if delay > 0:
                    time.sleep(delay)
            pubs[suffix].put(msg.encode())
            sent += 1
    finally:
        for p in pubs.values():
            p.undeclare()
    return sent


"""The bridge against a fake ROS 2 node written from rmw_zenoh's design document, through two routers.

The fake node is a Zenoh session on its own router (standing in for rmw_zenohd) that behaves as
rmw_zenoh does: it subscribes to the exact key with the RIHS01 hash, drops a sample without the 33-byte
attachment, decodes CDR with mcap-ros2-support (not rosbags), and publishes with an attachment and
liveliness tokens. It receives our /scan and /tf, and its /goal_pose drives the stack.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
import pytest
import zenoh
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from navlib import scenario as scenario_mod
from schemas import LocalGrid, NavState, Pose, SimControl, keys
from services.ros2_bridge import core, rmw
from services.runtime.zconfig import ZenohOptions
from zenav.testing import Probe, Router, ServiceProcess, wait_until

pytestmark = pytest.mark.integration

# Everything the fake node knows comes from design.md, written out here, not from our rmw module.
LASERSCAN_HASH = "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
POSESTAMPED_HASH = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
ODOMETRY_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"   # as test_ros2_rmw pins it
INITIALPOSE_HASH = "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e"


@pytest.fixture
def plain_router(monkeypatch):
    """One router without credentials for both sides, as a ROS machine's rmw_zenohd is (the stack's own router
    is authenticated: the two-router test below keeps them apart, as a deployment does). No session in the
    test sends credentials either (ZENAV_AUTH=off): a plain router refuses a client that does."""
    monkeypatch.setenv("ZENAV_AUTH", "off")
    with Router(secure=False) as r:
        yield r


class FakeRosNode:
    """A ROS 2 node as rmw_zenoh makes one, in plain Zenoh."""

    def __init__(self, endpoint: str, domain: int = 0):
        self.domain = domain
        self.session = zenoh.open(ZenohOptions(mode="peer", connect=[endpoint]).to_config())
        self.zid = str(self.session.zid())
        self.lock = threading.Lock()
        self.received: dict[str, list] = {}
        self.dropped_no_attachment = 0
        self.entities = [self.session.liveliness().declare_token(
            f"@ros2_lv/{domain}/{self.zid}/0/0/NN/%/%/fake_rviz")]

    def subscribe(self, topic: str, msgtype: str, dds: str, type_hash: str) -> None:
        decode = generate_dynamic(msgtype, core.msgdef(msgtype))[msgtype]

        def cb(sample: zenoh.Sample) -> None:
            if sample.attachment is None:         # rmw_subscription_data.cpp: "Unable to obtain attachment"
                self.dropped_no_attachment += 1
                return
            att = sample.attachment.to_bytes()
            assert len(att) == 33 and att[16] == 16
            msg = decode(sample.payload.to_bytes())
            with self.lock:
                self.received.setdefault(topic, []).append(msg)

        self.entities.append(self.session.declare_subscriber(f"{self.domain}/{topic}/{dds}/{type_hash}", cb))
        self.entities.append(self.session.liveliness().declare_token(
            f"@ros2_lv/{self.domain}/{self.zid}/0/{len(self.entities)}/MS/%/%/fake_rviz/%{topic}/{dds}/{type_hash}/"
            "::,10:,:,:,,"))

    def got(self, topic: str) -> list:
        with self.lock:
            return list(self.received.get(topic, []))

    def publisher(self, topic: str, dds: str, type_hash: str):
        key = f"{self.domain}/{topic}/{dds}/{type_hash}"
        self.entities.append(self.session.liveliness().declare_token(
            f"@ros2_lv/{self.domain}/{self.zid}/0/{len(self.entities)}/MP/%/%/fake_rviz/%{topic}/{dds}/{type_hash}/"
            "::,10:,:,:,,"))
        pub = self.session.declare_publisher(key)
        self.entities.append(pub)
        return pub

    def tokens(self) -> list[str]:
        return [str(r.ok.key_expr) for r in self.session.liveliness().get(f"@ros2_lv/{self.domain}/**", timeout=2.0)
                if r.ok is not None]

    def close(self) -> None:
        try:
            for e in reversed(self.entities):
                e.undeclare()
        finally:
            self.session.close()


def goal_pose_cdr(x: float, y: float, yaw: float) -> bytes:
    name = "geometry_msgs/msg/PoseStamped"
    enc = serialize_dynamic(name, core.msgdef(name))[name]
    return enc({"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "map"},
                "pose": {"position": {"x": x, "y": y, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}})


def test_fake_ros_node_sees_scan_and_tf_and_its_goal_drives_the_stack(tmp_path):
    scen_file = str(Path(__file__).parent / "data" / "ros2_short.yaml")
    scen = scenario_mod.load(scen_file)
    gx, gy, gyaw = scen.goal.pose
    with Router() as stack, Router(secure=False) as ros_router:      # rmw_zenohd: no auth by default
        ros = FakeRosNode(ros_router.endpoint)
        probe = Probe(stack.endpoint)
        procs = []
        try:
            ros.subscribe("scan", "sensor_msgs/msg/LaserScan", "sensor_msgs::msg::dds_::LaserScan_", LASERSCAN_HASH)
            ros.subscribe("tf", "tf2_msgs/msg/TFMessage", "tf2_msgs::msg::dds_::TFMessage_", TF_HASH)
            goal_pub = ros.publisher("goal_pose", "geometry_msgs::msg::dds_::PoseStamped_", POSESTAMPED_HASH)
            for suffix in (keys.NAV_STATUS, keys.SIM_TRUTH, keys.GOAL, keys.PLAN):
                probe.record(suffix)
            procs = [ServiceProcess(n, stack.endpoint, *a, log_dir=tmp_path) for n, a in (
                ("planner", ("--scenario", scen_file)), ("sensor_sim", ("--scenario", scen_file, "--lockstep")),
                ("motor_bridge", ("--watchdog-clock", "base")), ("local_map", ()), ("behavior", ()),
                ("ros2_bridge", ("--ros2-connect", ros_router.endpoint)))]
            probe.wait_alive("planner", "sensor_sim", "motor_bridge", "local_map", "behavior", "ros2_bridge",
                             timeout=40.0)

            # /tf reaches a ROS subscriber that insists on the attachment and the hash (the paused
            # simulator republishes its state; scans come once it runs)
            def frames():
                return {(t.header.frame_id, t.child_frame_id) for m in ros.got("tf") for t in m.transforms}
            wait_until(lambda: frames() >= {("odom", "base_link"), ("map", "odom")}, 15.0, "odom and map TF")

            # the bridge is in the ROS graph: a node token and endpoint tokens, and no /cmd_vel subscription
            toks = [t for t in ros.tokens() if "/zenav" in t]
            assert any(t.split("/")[5] == "NN" and t.endswith("/zenav") for t in toks)
            eps = [rmw.parse_entity_token(t) for t in toks if t.split("/")[5] != "NN"]
            subs = {e.topic for e in eps if e.kind == "MS"}
            assert subs == {"/goal_pose", "/initialpose"}
            assert {"/scan", "/tf", "/odom", "/local_map", "/plan"} <= {e.topic for e in eps if e.kind == "MP"}
            assert next(e for e in eps if e.topic == "/local_map").qos.transient_local

            # junk first: no attachment, malformed CDR; then the real goal (with an attachment)
            goal_pub.put(goal_pose_cdr(gx, gy, gyaw))
            goal_pub.put(b"\x00\x01\x00\x00\xff", attachment=rmw.Attachment(1, 0, bytes(16)).encode())
            att = rmw.Attachment(2, 1_000_000_000, bytes(range(16))).encode()
            goal_pub.put(goal_pose_cdr(gx, gy, gyaw), attachment=att)
            goal = probe.wait_for(keys.GOAL, timeout=10.0)
            assert goal.id == "ros2-goal-0" and (goal.pose.x, goal.pose.y) == pytest.approx((gx, gy))
            assert len(probe.got(keys.GOAL)) == 1   # the two bad samples were dropped
            probe.wait_for(keys.NAV_STATUS, lambda s: s.goal_id == goal.id and s.state == NavState.ACTIVE, 15.0)
            start = probe.wait_for(keys.SIM_TRUTH, timeout=10.0).pose
            d0 = math.hypot(gx - start.x, gy - start.y)
            assert probe.wait_for(keys.PLAN, lambda p: p.goal_id == goal.id, 15.0).ok
            probe.put(keys.SIM_CONTROL, SimControl(command="start"))
            scan = wait_until(lambda: ros.got("scan"), 15.0, "/scan at the fake ROS node")[0]
            assert scan.header.frame_id == "laser" and len(scan.ranges) > 10 and scan.angle_increment > 0
            wait_until(lambda: ("base_link", "laser") in frames(), 5.0, "the laser's TF")
            assert ros.dropped_no_attachment == 0
            # it drives to the ROS goal: within a metre of it (the full run is test_stack's business)
            wait_until(lambda: math.hypot(gx - probe.got(keys.SIM_TRUTH)[-1].pose.x,
                                          gy - probe.got(keys.SIM_TRUTH)[-1].pose.y) < min(1.0, d0 - 1.0),
                       40.0, "the robot to approach the ROS goal", poll=0.1)
            assert all(p.alive for p in procs), [p.name for p in procs if not p.alive]
        finally:
            for p in reversed(procs):
                p.stop()
            probe.close()
            ros.close()
    log = next(p for p in procs if p.name == "ros2_bridge").log()
    assert "no_attachment" in log and "malformed" in log, log[-2000:]


def test_zenav_up_ros2_joins_a_ros_router_for_the_whole_run(tmp_path):
    """The user's command: `zenav up --ros2 --ros2-connect ENDPOINT` runs the stack on its own
    (authenticated) router with the bridge on the ROS machine's router: the fake ROS node hears /scan and
    /odom while the run goes on, and the run still ends at its goal."""
    import subprocess
    import sys

    from zenav.testing import free_port

    scen_file = str(Path(__file__).parent / "data" / "ros2_short.yaml")
    with Router(secure=False) as ros_router:
        ros = FakeRosNode(ros_router.endpoint)
        try:
            ros.subscribe("scan", "sensor_msgs/msg/LaserScan", "sensor_msgs::msg::dds_::LaserScan_", LASERSCAN_HASH)
            ros.subscribe("odom", "nav_msgs/msg/Odometry", "nav_msgs::msg::dds_::Odometry_", ODOMETRY_HASH)
            up = subprocess.run([sys.executable, "-m", "zenav.cli", "up", "--lockstep", "--scenario", scen_file,
                                 "--port", str(free_port()), "--out", str(tmp_path / "out"), "--ros2",
                                 "--ros2-connect", ros_router.endpoint], capture_output=True, text=True, timeout=180)
            assert up.returncode == 0, up.stdout[-2000:] + up.stderr[-2000:]
            assert len(ros.got("scan")) >= 20 and len(ros.got("scan")[0].ranges) > 10
            assert ros.got("odom") and ros.dropped_no_attachment == 0
        finally:
            ros.close()


def test_rviz_initialpose_sets_the_localizers_estimate(tmp_path):
    """RViz's 2D Pose Estimate from the ROS side (a PoseWithCovarianceStamped on /initialpose) reaches the
    localizer through the bridge: its first pose is the one given, its spread the covariance's."""
    from navlib.mapio import save_map_yaml
    from schemas import Odometry
    from test_localizer import no_return_scan, small_room

    map_yaml = save_map_yaml(small_room(), tmp_path / "room.yaml")
    name = "geometry_msgs/msg/PoseWithCovarianceStamped"
    enc = serialize_dynamic(name, core.msgdef(name))[name]
    cov = [0.0] * 36
    cov[0] = cov[7] = 0.02 ** 2
    cov[35] = 0.02 ** 2
    x, y, yaw = 1.2, 1.6, 0.4
    cdr = enc({"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "map"},
               "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                                 "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}},
                        "covariance": cov}})
    with Router() as stack, Router(secure=False) as ros_router:
        ros = FakeRosNode(ros_router.endpoint)
        probe = Probe(stack.endpoint)
        procs = []
        try:
            pub = ros.publisher("initialpose", "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_", INITIALPOSE_HASH)
            probe.record(keys.POSE)
            procs = [ServiceProcess("localizer", stack.endpoint, "--map", str(map_yaml), log_dir=tmp_path),
                     ServiceProcess("ros2_bridge", stack.endpoint, "--ros2-connect", ros_router.endpoint, log_dir=tmp_path)]
            probe.wait_alive("localizer", "ros2_bridge", timeout=60.0)
            stamp = [1.0]

            def poses():
                if not probe.got(keys.POSE):   # RViz sends once; a user clicks again if nothing happened
                    pub.put(cdr, attachment=rmw.Attachment(int(stamp[0] * 10), 0, bytes(range(16))).encode())
                probe.put(keys.ODOM, Odometry(stamp=stamp[0], pose=Pose()))
                probe.put(keys.SCAN, no_return_scan(stamp[0]))
                stamp[0] += 0.1
                return probe.got(keys.POSE)

            first = wait_until(poses, 20.0, "a pose from the localizer after /initialpose", poll=0.2)[0]
            assert first.pose.as_tuple() == pytest.approx((x, y, yaw), abs=0.03)
            assert first.covariance is not None and math.sqrt(float(np.asarray(first.covariance)[0, 0])) < 0.1
        finally:
            for p in reversed(procs):
                p.stop()
            probe.close()
            ros.close()


def test_latched_local_map_reaches_a_late_joining_transient_local_subscriber(plain_router):
    router = plain_router
    """The late joiner is configured as rmw_zenoh configures a RELIABLE + TRANSIENT_LOCAL subscription: an
    advanced subscriber querying history, detecting late publishers, recovering by heartbeat
    (rmw_subscription_data.cpp)."""
    import zenoh.ext

    from services.ros2_bridge.service import RosSide
    from services.runtime.config import load_config

    cfg = load_config()
    side = RosSide(ZenohOptions(mode="client", connect=[router.endpoint]), cfg.ros2_bridge).open()
    late = zenoh.open(ZenohOptions(mode="peer", connect=[router.endpoint]).to_config())
    got = []
    try:
        pub = side.publisher("local_map", "/local_map", core.ROS_TYPES["local_map"])
        (grid,) = core.ToRos(cfg.ros2_bridge, cfg.robot).convert(
            "local_map", LocalGrid(stamp=1.0, origin=Pose(),
                                   resolution=0.5, size=2.0,
                                   points=np.zeros((1, 2), np.float32)), 1.0)
        pub.put(grid.msg)                      # published before the subscriber exists
        sub = zenoh.ext.declare_advanced_subscriber(
            late, pub.key, lambda s: got.append((s.payload.to_bytes(), s.attachment)),
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1), subscriber_detection=True,
            recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True))
        wait_until(lambda: got, 10.0, "the cached map at the late joiner")
        data, att = got[0]
        assert att is not None and len(att.to_bytes()) == 33
        name = core.ROS_TYPES["local_map"]
        assert generate_dynamic(name, core.msgdef(name))[name](data).info.width == 4
        sub.undeclare()
    finally:
        late.close()
        side.close()


def test_plain_key_mode_on_one_router_keeps_zenav_and_ros_keys_apart(plain_router):
    router = plain_router
    """zenoh-bridge-ros2dds style: raw CDR on ros2/<topic>, no attachment. Both bridge sessions share one
    router here, and nothing the bridge sends is mistaken for zenav traffic or comes back in."""
    from schemas import Goal, LaserScan
    from services.ros2_bridge.service import RosSide, Ros2BridgeService
    from services.runtime import Node
    from services.runtime.config import load_config

    cfg = load_config(overrides=["ros2_bridge.plain_keys=true"])
    opts = ZenohOptions(mode="client", connect=[router.endpoint])
    node = Node("ros2_bridge", zenoh_opts=opts, config=cfg, install_signal_handlers=False)
    probe = Probe(router.endpoint, identity=None)        # a plain router: no credentials
    seen = []
    with node:
        svc = Ros2BridgeService(node, RosSide(opts, cfg.ros2_bridge).open())
        spinner = threading.Thread(target=node.spin)
        spinner.start()
        try:
            plain = probe.session.declare_subscriber("ros2/scan", lambda s: seen.append(
                (s.payload.to_bytes(), s.attachment)))
            every = []
            allkeys = probe.session.declare_subscriber("**", lambda s: every.append(str(s.key_expr)))
            probe.record("scan")
            probe.record("goal")
            scan = LaserScan(stamp=1.0, angle_min=-1.0, angle_increment=0.05, range_min=0.1, range_max=4.0,
                             ranges=np.full(41, 1.5, np.float32))
            wait_until(lambda: probe.put("scan", scan) or seen, 10.0, "plain /scan", poll=0.1)
            data, att = seen[0]
            assert att is None
            name = core.ROS_TYPES["scan"]
            assert len(generate_dynamic(name, core.msgdef(name))[name](data).ranges) == 41
            probe.session.put("ros2/goal_pose", goal_pose_cdr(2.0, 1.0, 0.0))   # no attachment: plain mode
            goal = probe.wait_for("goal", timeout=10.0)
            assert isinstance(goal, Goal) and goal.pose.x == pytest.approx(2.0)
            # an echo of our scans would have come back before the goal made its longer round trip
            assert len(probe.got("scan")) == len([k for k in every if k == "robot/r1/scan"])
            assert all(isinstance(m, LaserScan) for m in probe.got("scan"))   # no CDR on zenav keys
            assert not [k for k in every if k.startswith("robot/") and "ros2" in k]
            plain.undeclare()
            allkeys.undeclare()
        finally:
            node.stop()
            spinner.join(5.0)
            svc.close()
            probe.close()


def test_domain_and_namespace_flags_reach_keys_and_tokens(plain_router):
    router = plain_router
    from services.ros2_bridge.service import add_ros2_args, setup
    from services.runtime import Node, service_parser

    parser = service_parser("ros2_bridge", "")
    add_ros2_args(parser)
    args = parser.parse_args(["--ros2-connect", router.endpoint, "--ros2-domain", "7", "--ros2-namespace", "/r1"])
    node = Node("ros2_bridge", zenoh_opts=ZenohOptions(mode="client", connect=[router.endpoint]),
                install_signal_handlers=False)
    with node:
        svc = setup(node, args)
        try:
            assert svc.pubs["scan"].key == ("7/r1/scan/sensor_msgs::msg::dds_::LaserScan_/" + LASERSCAN_HASH)
            toks = [str(r.ok.key_expr) for r in node.session.liveliness().get("@ros2_lv/7/**", timeout=2.0)
                    if r.ok is not None]
            assert any(t.endswith("/NN/%/%r1/zenav") for t in toks)
            assert any("/MS/%/%r1/zenav/%r1%goal_pose/" in t for t in toks)
        finally:
            svc.close()

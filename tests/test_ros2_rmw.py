"""rmw_zenoh wire format (golden values from ros2/rmw_zenoh docs/design.md) and the ROS conversions.

The CDR payloads are checked against a second, independent implementation (mcap-ros2-support): it
decodes what rosbags wrote and re-encodes it to the same bytes.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from schemas import BaseCommand, BehaviorState, Goal, InitialPose, LaserScan, LocalGrid, Module, Odometry, Path, Pose, Pose2D
from services.ros2_bridge import core, rmw
from services.runtime.config import ConfigError, load_config

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"  # design.md
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"


# --- golden values from docs/design.md -------------------------------------------------------------------
def test_data_keys_match_design_md():
    assert core.rihs01("std_msgs/msg/String") == STRING_HASH
    assert rmw.data_key(0, rmw.fully_qualified("chatter"), "std_msgs/msg/String", STRING_HASH) == \
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert rmw.data_key(0, rmw.fully_qualified("chatter", "/robot1"), "std_msgs/msg/String", STRING_HASH) == \
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert rmw.data_key(2, "/add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH) == \
        f"2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/{ADD_TWO_INTS_HASH}"
    k = rmw.parse_data_key(f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
    assert (k.domain, k.topic, k.msgtype, k.type_hash) == (0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH)


def test_liveliness_tokens_match_design_md():
    listener = rmw.NodeInfo(domain=2, zid="aac3178e146ba6f1fc6e6a4085e77f21", nid=0, name="listener")
    assert rmw.node_token(listener) == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    assert rmw.entity_token(listener, 10, rmw.SUBSCRIPTION, "/chatter", "std_msgs/msg/String", STRING_HASH,
                            rmw.Qos(depth=10)) == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,")
    talker = rmw.NodeInfo(domain=2, zid="8b20917502ee955ac4476e0266340d5c", nid=0, name="talker")
    assert rmw.entity_token(talker, 10, rmw.PUBLISHER, "/chatter", "std_msgs/msg/String", STRING_HASH,
                            rmw.Qos(depth=7)) == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,7:,:,:,,")
    server = rmw.NodeInfo(domain=2, zid="f9980ee0495eaafb3e38f0d19e2eae12", nid=0, name="add_two_ints_server")
    assert rmw.entity_token(server, 10, rmw.SERVICE, "/add_two_ints", "example_interfaces/srv/AddTwoInts",
                            ADD_TWO_INTS_HASH, rmw.Qos(depth=10)) == (
        "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/%add_two_ints/"
        f"example_interfaces::srv::dds_::AddTwoInts_/{ADD_TWO_INTS_HASH}/::,10:,:,:,,")


def test_qos_field_defaults_are_empty_and_others_are_numbers():
    assert rmw.Qos().keyexpr() == "::,:,:,:,,"                      # all rmw_zenoh defaults
    assert rmw.Qos(durability=rmw.TRANSIENT_LOCAL, depth=1).keyexpr() == ":1:,1:,:,:,,"
    assert rmw.Qos(reliability=rmw.BEST_EFFORT, depth=5).keyexpr() == "2::,5:,:,:,,"
    assert rmw.Qos(history=rmw.KEEP_ALL).keyexpr() == "::2,:,:,:,,"
    for q in (rmw.Qos(), rmw.Qos(durability=1, depth=1), rmw.Qos(reliability=2, history=2, depth=7)):
        assert rmw.parse_qos(q.keyexpr()) == q
    with pytest.raises(rmw.RmwFormatError):
        rmw.parse_qos("::,10:,:,:")


def test_namespaced_token_mangles_every_slash():
    node = rmw.NodeInfo(domain=0, zid="ab", nid=0, name="zenav", namespace="/robots/r1")
    tok = rmw.entity_token(node, 3, rmw.PUBLISHER, rmw.fully_qualified("scan", "/robots/r1"),
                           "sensor_msgs/msg/LaserScan", core.rihs01("sensor_msgs/msg/LaserScan"), core.qos_for("scan"))
    assert tok.split("/")[6:10] == ["%", "%robots%r1", "zenav", "%robots%r1%scan"]
    ep = rmw.parse_entity_token(tok)
    assert (ep.topic, ep.namespace, ep.msgtype, ep.qos.depth) == ("/robots/r1/scan", "/robots/r1",
                                                                    "sensor_msgs/msg/LaserScan", 10)


def test_attachment_is_33_bytes_little_endian():
    gid = bytes(range(16))
    raw = rmw.Attachment(sequence=1, source_time_ns=1_700_000_000_123_456_789, gid=gid).encode()
    assert len(raw) == 33
    assert raw == (b"\x01\x00\x00\x00\x00\x00\x00\x00" + struct.pack("<q", 1_700_000_000_123_456_789)
                   + b"\x10" + gid)
    back = rmw.parse_attachment(raw)
    assert (back.sequence, back.source_time_ns, back.gid) == (1, 1_700_000_000_123_456_789, gid)
    for bad in (None, raw[:32], raw + b"\x00", raw[:16] + b"\x08" + gid):
        with pytest.raises(rmw.RmwFormatError):
            rmw.parse_attachment(bad)


def test_type_hashes_pinned_and_equal_in_jazzy_kilted_lyrical():
    from rosbags.typesys import Stores, get_typestore

    pinned = {  # /work/shared/notes/ros2-interop.md, computed with rosbags; ros2 topic info -v prints them
        "sensor_msgs/msg/LaserScan": "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
        "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
        "nav_msgs/msg/OccupancyGrid": "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
        "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
        "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
        "geometry_msgs/msg/PoseStamped": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
        "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
        "geometry_msgs/msg/TwistStamped": "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
        "geometry_msgs/msg/PolygonStamped": "RIHS01_b7cf07932f1523d4b4088075945c1a0141f7cd21da87cc940fc61652e9138b46",
        "geometry_msgs/msg/PoseWithCovarianceStamped":
            "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
    }
    assert set(core.ROS_TYPES.values()) - {"std_msgs/msg/String"} == set(pinned)
    for msgtype, h in pinned.items():
        assert core.rihs01(msgtype) == h
        for store in (Stores.ROS2_KILTED, Stores.ROS2_LYRICAL):
            assert get_typestore(store).hash_rihs01(msgtype) == h, (store, msgtype)
    key = rmw.data_key(0, "/scan", "sensor_msgs/msg/LaserScan", pinned["sensor_msgs/msg/LaserScan"])
    assert key == f"0/scan/sensor_msgs::msg::dds_::LaserScan_/{pinned['sensor_msgs/msg/LaserScan']}"


# --- CDR against an independent codec --------------------------------------------------------------------
def _messages():
    cfg = load_config()
    to = core.ToRos(cfg.ros2_bridge, cfg.robot)
    scan = LaserScan(stamp=12.25, angle_min=-2.0, angle_increment=0.0175, range_min=0.05, range_max=8.0,
                     ranges=np.array([1.0, np.inf, 2.5, np.nan] * 30, np.float32), sensor_pose=Pose(x=0.1))
    msgs = [*to.convert("scan", scan, 12.25),
            *to.convert("odom", Odometry(stamp=12.2, pose=Pose(x=1.0, y=2.0, yaw=0.5), linear=0.3, angular=-0.1), 12.2),
            *to.convert("pose", Pose2D(stamp=12.2, pose=Pose(x=3.0, y=1.0, yaw=1.0)), 12.2),
            *to.convert("local_map", LocalGrid(stamp=12.2, origin=Pose(x=1.0, y=2.0, yaw=0.5), resolution=0.1,
                                               size=2.0, points=np.array([[0.0, 0.0], [0.95, -0.95]], np.float32)), 12.2),
            *to.convert("plan", Path(stamp=1.0, poses=np.array([[0, 0, 0], [1, 1, 0.5]], np.float64)), 1.0),
            *to.convert("behavior/state", BehaviorState(module=Module.FSTM, reason="gap ahead"), 1.0),
            *to.convert("base/cmd", BaseCommand(linear=0.2, angular=0.1), 1.0),
            to.footprint(1.0)]
    return to, msgs


def test_cdr_round_trips_through_mcap_ros2_byte_for_byte():
    _, msgs = _messages()
    assert {m.stream for m in msgs} == {"scan", "tf", "odom", "local_map", "plan", "behavior", "cmd_vel",
                                        "footprint"}
    for m in msgs:
        data = core.serialize(m.msg, m.msgtype)
        assert data[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation
        name = m.msgtype
        decoded = generate_dynamic(name, core.msgdef(name))[name](data)
        assert serialize_dynamic(name, core.msgdef(name))[name](decoded) == data, name


def test_inbound_cdr_from_the_independent_encoder_reads_back_byte_for_byte():
    """The other direction: what a ROS node sends (written here by mcap-ros2's encoder, not rosbags) is read
    by the bridge's rosbags types and written again to the same bytes: RViz's goal and pose estimate, and
    the stamped command a ROS base driver receives (cmd_vel_stamped)."""
    q = {"x": 0.0, "y": 0.0, "z": math.sin(0.35), "w": math.cos(0.35)}
    header = {"stamp": {"sec": 7, "nanosec": 250_000_000}, "frame_id": "map"}
    pose = {"position": {"x": 1.5, "y": -2.0, "z": 0.0}, "orientation": q}
    values = {
        "geometry_msgs/msg/PoseStamped": {"header": header, "pose": pose},
        "geometry_msgs/msg/PoseWithCovarianceStamped": {"header": header, "pose": {
            "pose": pose, "covariance": [0.01 * k for k in range(36)]}},
        "geometry_msgs/msg/TwistStamped": {"header": header, "twist": {
            "linear": {"x": 0.3, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.2}}},
    }
    for name, v in values.items():
        data = serialize_dynamic(name, core.msgdef(name))[name](v)
        ours = core.deserialize(data, name)
        assert core.serialize(ours, name) == data, name
        assert core.seconds(ours.header.stamp) == pytest.approx(7.25)
    cfg = load_config().ros2_bridge
    goal = core.goal_from_ros(core.deserialize(serialize_dynamic(
        "geometry_msgs/msg/PoseStamped", core.msgdef("geometry_msgs/msg/PoseStamped"))["geometry_msgs/msg/PoseStamped"](
        values["geometry_msgs/msg/PoseStamped"]), "geometry_msgs/msg/PoseStamped"), cfg, 0)
    assert (goal.pose.x, goal.pose.y, goal.pose.yaw) == pytest.approx((1.5, -2.0, 0.7))


def test_conversions_carry_the_values():
    to, msgs = _messages()
    by = {}
    for m in msgs:
        by.setdefault(m.stream, []).append(m.msg)
    scan = by["scan"][0]
    assert scan.header.frame_id == "laser" and len(scan.ranges) == 120
    assert scan.angle_max == pytest.approx(-2.0 + 119 * 0.0175, abs=1e-6)
    assert core.seconds(scan.header.stamp) == pytest.approx(12.25)
    odom = by["odom"][0]
    assert core.yaw_of(odom.pose.pose.orientation) == pytest.approx(0.5)
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    frames = {(t.header.frame_id, t.child_frame_id): t for tf in by["tf"] for t in tf.transforms}
    assert set(frames) == {("base_link", "laser"), ("odom", "base_link"), ("map", "odom")}
    # map -> odom (+) odom -> base_link is the map pose
    mo, ob = frames[("map", "odom")].transform, frames[("odom", "base_link")].transform
    comp = core.compose((mo.translation.x, mo.translation.y, core.yaw_of(mo.rotation)),
                        (ob.translation.x, ob.translation.y, core.yaw_of(ob.rotation)))
    assert comp == pytest.approx((3.0, 1.0, 1.0))
    grid = by["local_map"][0]
    assert (grid.info.width, grid.info.height) == (20, 20) and int((grid.data == 100).sum()) == 2
    # cell of the point at the window centre, and the origin corner in the odom frame
    assert grid.data[10 * 20 + 10] == 100 and grid.data[0 * 20 + 19] == 100
    corner = core.compose((1.0, 2.0, 0.5), (-1.0, -1.0, 0.0))
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == pytest.approx(corner[:2])
    assert by["behavior"][0].data == "FSTM: gap ahead"
    assert by["cmd_vel"][0].linear.x == 0.2 and by["cmd_vel"][0].angular.z == 0.1
    assert len(by["footprint"][0].polygon.points) == 16


def test_cmd_vel_stamped_is_configurable():
    cfg = load_config(overrides=["ros2_bridge.cmd_vel_stamped=true"])
    (m,) = core.ToRos(cfg.ros2_bridge, cfg.robot).convert("base/cmd", BaseCommand(linear=0.1, angular=0.0), 3.0)
    assert m.msgtype == "geometry_msgs/msg/TwistStamped" and m.msg.twist.linear.x == 0.1


def test_config_has_no_way_to_bridge_ros_cmd_vel_in_and_rejects_loops():
    with pytest.raises(ConfigError, match="cmd_vel"):
        load_config(overrides=["ros2_bridge.subscribe.cmd_vel=/cmd_vel"])
    with pytest.raises(ConfigError, match="both published and subscribed"):
        load_config(overrides=["ros2_bridge.subscribe.scan=scan"])
    with pytest.raises(ConfigError, match="both published and subscribed"):
        load_config(overrides=["ros2_bridge.subscribe.scan=/scan"])      # the same name, absolute
    assert load_config(overrides=["ros2_bridge.subscribe.scan=scan", "ros2_bridge.publish.scan=''"]) \
        .ros2_bridge.subscribe.scan == "scan"


# --- inbound: decoded, or counted and dropped -----------------------------------------------------------
def _goal_cdr(x=1.5, y=-0.5, yaw=0.7, frame="map"):
    ps = core.typestore().types["geometry_msgs/msg/PoseStamped"](header=core.header(5.0, frame),
                                                                 pose=core.ros_pose(x, y, yaw))
    return core.serialize(ps, "geometry_msgs/msg/PoseStamped")


def test_inbound_goal_and_every_drop_reason():
    cfg = load_config().ros2_bridge
    own = rmw.gid_for("own")
    inb = core.Inbound(cfg, own_gids={own})
    key = inb.expected_key("goal", "/goal_pose")
    att = rmw.Attachment(1, 5_000_000_000, rmw.gid_for("rviz")).encode()
    goal = inb.accept("goal", key, key, _goal_cdr(), att)
    assert isinstance(goal, Goal) and goal.pose.x == 1.5 and goal.pose.yaw == pytest.approx(0.7)
    assert goal.tolerance == cfg.goal_tolerance
    wrong_hash = key.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64
    cases = [
        ("no_attachment", dict(key=key, payload=_goal_cdr(), attachment=None)),
        ("bad_attachment", dict(key=key, payload=_goal_cdr(), attachment=b"\x02" * 20)),
        ("own", dict(key=key, payload=_goal_cdr(), attachment=rmw.Attachment(1, 0, own).encode())),
        ("wrong_key", dict(key=wrong_hash, payload=_goal_cdr(), attachment=att)),
        ("malformed", dict(key=key, payload=b"\x00\x01\x00\x00\x01", attachment=att)),
        ("malformed", dict(key=key, payload=b"garbage", attachment=att)),
        ("invalid", dict(key=key, payload=_goal_cdr(frame="odom"), attachment=att)),
        ("invalid", dict(key=key, payload=_goal_cdr(x=math.nan), attachment=att)),
    ]
    for reason, kw in cases:
        before = inb.dropped[reason]
        assert inb.accept("goal", kw["key"], key, kw["payload"], kw["attachment"]) is None, reason
        assert inb.dropped[reason] == before + 1, reason
    assert sum(inb.dropped.values()) == len(cases) and inb.accepted["goal"] == 1


def test_inbound_initialpose_scan_and_odom():
    cfg = load_config().ros2_bridge
    inb = core.Inbound(cfg)
    att = rmw.Attachment(1, 0, rmw.gid_for("x")).encode()
    ts = core.typestore().types
    cov = np.zeros(36)
    cov[0], cov[7], cov[35] = 0.25, 0.04, 0.01
    ip = ts["geometry_msgs/msg/PoseWithCovarianceStamped"](
        header=core.header(1.0, "map"),
        pose=ts["geometry_msgs/msg/PoseWithCovariance"](pose=core.ros_pose(2.0, 3.0, -1.0), covariance=cov))
    k = inb.expected_key("initialpose", "/initialpose")
    msg = inb.accept("initialpose", k, k, core.serialize(ip, core.ROS_TYPES["initialpose"]), att)
    assert isinstance(msg, InitialPose) and (msg.std_xy, msg.std_yaw) == pytest.approx((math.hypot(0.5, 0.2) / math.sqrt(2), 0.1))
    _, msgs = _messages()
    scan = next(m for m in msgs if m.stream == "scan")
    k = inb.expected_key("scan", "/scan")
    back = inb.accept("scan", k, k, core.serialize(scan.msg, scan.msgtype), att)
    assert isinstance(back, LaserScan) and len(back.ranges) == 120 and back.angle_increment == pytest.approx(0.0175)
    odom = next(m for m in msgs if m.stream == "odom")
    k = inb.expected_key("odom", "/odom")
    back = inb.accept("odom", k, k, core.serialize(odom.msg, odom.msgtype), att)
    assert isinstance(back, Odometry) and back.pose.yaw == pytest.approx(0.5) and back.linear == pytest.approx(0.3)


def test_inbound_ros_scan_carries_the_configured_laser_mount():
    """A ROS laser is rarely at base_link's origin; the bridge reads no /tf_static, so its mount comes from
    config and reaches local_map as the scan's sensor_pose (a laser 0.2 m ahead sees walls 0.2 m closer)."""
    cfg = load_config().ros2_bridge.model_copy(update={"laser_pose": (0.2, -0.05, math.pi)})
    inb = core.Inbound(cfg)
    att = rmw.Attachment(1, 0, rmw.gid_for("x")).encode()
    _, msgs = _messages()
    scan = next(m for m in msgs if m.stream == "scan")
    k = inb.expected_key("scan", "/scan")
    back = inb.accept("scan", k, k, core.serialize(scan.msg, scan.msgtype), att)
    assert back.sensor_pose.as_tuple() == pytest.approx((0.2, -0.05, math.pi))
    assert core.Inbound(load_config().ros2_bridge).accept("scan", k, k, core.serialize(scan.msg, scan.msgtype),
                                                         att).sensor_pose.as_tuple() == (0.0, 0.0, 0.0)

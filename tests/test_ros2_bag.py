"""zenav record / play: rosbag2 + MCAP written with rosbags, read back with the independent mcap reader;
the shipped run replays to the decisions it recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from schemas import BaseCommand, BehaviorState, LaserScan, LocalGrid, Module, Odometry, Path as PathMsg, Pose, Pose2D
from services.ros2_bridge import core
from services.runtime.config import load_config
from zenav import bag

SHIPPED = Path(__file__).parent / "data" / "ros2_short_run"


def _write_sample_bag(path: Path) -> None:
    w = bag.BagWriter(path, load_config())
    scan = LaserScan(stamp=0.1, angle_min=-1.5, angle_increment=0.01, range_min=0.05, range_max=5.0,
                     ranges=np.full(301, 2.0, np.float32))
    for m, suffix in ((Odometry(stamp=0.1, pose=Pose(x=0.5)), "odom"), (Pose2D(stamp=0.1, pose=Pose(x=1.5)), "pose"),
                      (scan, "scan"),
                      (LocalGrid(stamp=0.1, origin=Pose(), resolution=0.05, size=4.0,
                                 points=np.array([[1.0, 0.0]], np.float32)), "local_map"),
                      (PathMsg(stamp=0.0, poses=np.array([[0, 0, 0], [2, 0, 0]], np.float64)), "plan"),
                      (BehaviorState(stamp=0.1, module=Module.GTM, reason="free"), "behavior/state"),
                      (BaseCommand(stamp=0.1, linear=0.3, angular=0.0), "base/cmd")):
        assert w.write(suffix, m.encode())
    assert not w.write("scan", b"not msgpack") and w.bad == 1
    w.close()


def test_recording_read_back_with_mcap_holds_every_channel(tmp_path):
    path = tmp_path / "rec"
    _write_sample_bag(path)
    assert (path / "metadata.yaml").exists()
    (mcap_file,) = path.glob("*.mcap")
    decoded: dict[str, list] = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        schemas = {ch.topic: sch.name for sch, ch, _ in reader.iter_messages()}
        f.seek(0)
        for _, ch, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(ch.topic, []).append(msg)
    ros_topics = {"/scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry", "/tf": "tf2_msgs/msg/TFMessage",
                  "/local_map": "nav_msgs/msg/OccupancyGrid", "/plan": "nav_msgs/msg/Path",
                  "/footprint": "geometry_msgs/msg/PolygonStamped", "/zenav/behavior": "std_msgs/msg/String",
                  "/cmd_vel": "geometry_msgs/msg/Twist"}
    raw_topics = {f"/zenav/{s}": core.RAW_TYPE for s in ("odom", "pose", "scan", "local_map", "plan",
                                                         "behavior/state", "base/cmd")}
    assert schemas == ros_topics | raw_topics
    assert len(decoded["/scan"][0].ranges) == 301 and decoded["/scan"][0].header.frame_id == "laser"
    assert decoded["/zenav/behavior"][0].data == "GTM: free"
    assert sum(1 for v in decoded["/local_map"][0].data if v == 100) == 1
    frames = {(t.header.frame_id, t.child_frame_id) for m in decoded["/tf"] for t in m.transforms}
    assert frames == {("odom", "base_link"), ("map", "odom"), ("base_link", "laser")}
    raw = decoded["/zenav/scan"][0]
    assert raw.key == "scan" and LaserScan.decode(bytes(raw.data)).ranges.shape == (301,)


def test_a_message_arriving_after_the_recording_closed_is_counted_not_raised(tmp_path):
    w = bag.BagWriter(tmp_path / "rec", load_config())
    odom = Odometry(stamp=0.1, pose=Pose(x=0.5)).encode()
    assert w.write("odom", odom)
    w.close()
    assert not w.write("odom", odom) and w.late == 1
    w.close()                                                   # closing twice is harmless


def test_recording_never_overwrites(tmp_path):
    (tmp_path / "rec").mkdir()
    with pytest.raises(FileExistsError):
        bag.BagWriter(tmp_path / "rec", load_config())


def test_a_recording_named_like_a_ros1_bag_is_refused_before_it_starts(tmp_path):
    with pytest.raises(ValueError, match="without the .bag suffix"):
        bag.BagWriter(tmp_path / "run.bag", load_config())
    assert not (tmp_path / "run.bag").exists()
    from zenav.cli import main
    assert main(["up", "--record", str(tmp_path / "run.bag")]) == 2
    assert not (tmp_path / "run.bag").exists()


def test_shipped_run_replays_to_its_recorded_decisions():
    cfg = load_config()
    contents = bag.read_bag(SHIPPED, cfg)
    recorded = bag.recorded_decisions(contents)
    assert {r.module for r in recorded} >= {"GTM", "FSTM", "CFM"}   # the run switches behaviors
    replayed = bag.replay(contents, cfg)
    n, diffs = bag.compare(recorded, replayed)
    assert n >= 90 and diffs == []                                # about the whole 9 s run
    assert bag.replay(contents, cfg) == replayed                  # deterministic
    # the comparison can fail: another gain gives other decisions
    other = load_config(overrides=["behavior.k1=0.2", "behavior.safety_margin=0.25"])
    assert bag.compare(recorded, bag.replay(contents, other))[1]


def test_a_plain_ros_bag_with_laserscan_and_odometry_replays(tmp_path):
    """Only the ROS view (as from a real robot's rosbag2): scans and odometry drive the cores; odometry
    stands in for the map pose and the goal is given."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    cfg = load_config()
    contents = bag.read_bag(SHIPPED, cfg)
    to = core.ToRos(cfg.ros2_bridge, cfg.robot)
    path = tmp_path / "rosonly"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t_ns, suffix, m in contents.messages:
            for r in to.convert(suffix, m, m.stamp):
                if r.stream in ("scan", "odom"):
                    if r.stream not in conns:
                        conns[r.stream] = w.add_connection(f"/{r.stream}", r.msgtype, typestore=core.typestore())
                    w.write(conns[r.stream], t_ns, core.serialize(r.msg, r.msgtype))
    ros_only = bag.read_bag(path, cfg)
    assert ros_only.source == {"scan": "/scan", "odom": "/odom"}
    goal = contents.of("goal")[0]
    decisions = bag.replay(ros_only, cfg, goal=goal)
    assert len(decisions) == len(ros_only.of("scan"))
    assert {d.module for d in decisions} - {"IDLE"}                # it navigates, from ROS types alone


def test_zenav_play_cli_reports_the_shipped_run_reproduced(capsys):
    from zenav.cli import main

    assert main(["play", str(SHIPPED)]) == 0
    out = capsys.readouterr().out
    n, _ = bag.compare(bag.recorded_decisions(bag.read_bag(SHIPPED, load_config())), [])
    assert f"SAME: {n} of {n} recorded decisions reproduced" in out
    assert main(["play", str(SHIPPED), "--set", "behavior.k1=0.2", "--set", "behavior.safety_margin=0.25"]) == 1


def test_zenav_up_ros2_insists_on_an_endpoint_apart_from_its_own_router(capsys):
    from zenav.cli import main

    assert main(["up", "--ros2"]) == 2
    assert "--ros2-connect" in capsys.readouterr().err
    assert main(["up", "--ros2", "--ros2-connect", "tcp/127.0.0.1:7447"]) == 2
    assert "zenav's own router" in capsys.readouterr().err


@pytest.mark.integration
def test_zenav_play_live_feeds_scan_and_odom_into_a_running_local_map(router, probe, tmp_path):
    from schemas import Keys
    from zenav.testing import ServiceProcess

    contents = bag.read_bag(SHIPPED, load_config())
    scans = contents.of("scan")
    probe.record("local_map")
    with ServiceProcess("local_map", router.endpoint, log_dir=tmp_path):
        probe.wait_alive("local_map")
        # At the recorded rate: a local_map that cannot keep up keeps the newest scans only (by design).
        assert bag.feed(contents, probe.session, Keys("robot/r1"), rate=1.0) == len(scans) + len(contents.of("odom"))
        last = probe.wait_for("local_map", lambda g: g.scan_seq == scans[-1].seq, timeout=20.0)
    assert last.origin.x == pytest.approx(contents.of("odom")[-1].pose.x, abs=0.2)
    # every map is of a played scan, in the bag's order (how many it keeps up with is local_map's speed:
    # bench/bench_cores.py measures that)
    mapped = [g.scan_seq for g in probe.got("local_map")]
    assert set(mapped) <= {s.seq for s in scans} and mapped == sorted(mapped) and len(mapped) >= 2


@pytest.mark.integration
def test_zenav_up_record_writes_a_bag_that_mcap_reads_and_play_reproduces(tmp_path, capsys):
    """The live path: `zenav up --record` records the running stack; the independent mcap reader finds the
    ROS view and the raw channels, the ROS messages decode, and replaying the bag gives its decisions."""
    from zenav.cli import main
    from zenav.testing import free_port

    rec = tmp_path / "rec"
    scenario = Path(__file__).parent / "data" / "ros2_short.yaml"
    assert main(["up", "--lockstep", "--scenario", str(scenario), "--port", str(free_port()),
                 "--out", str(tmp_path / "out"), "--record", str(rec)]) == 0
    (mcap_file,) = rec.glob("*.mcap")
    counts: dict[str, int] = {}
    first: dict[str, object] = {}
    with open(mcap_file, "rb") as f:
        for _, ch, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            first.setdefault(ch.topic, msg)
    for topic in ("/scan", "/odom", "/tf", "/local_map", "/plan", "/footprint", "/zenav/behavior",
                  "/zenav/scan", "/zenav/odom", "/zenav/goal", "/zenav/behavior/state", "/zenav/base/cmd"):
        assert counts.get(topic, 0) > 0, f"{topic} missing from the recording: {sorted(counts)}"
    assert counts["/scan"] >= 50 and len(first["/scan"].ranges) > 0
    assert first["/local_map"].info.resolution == pytest.approx(load_config().local_map.resolution)
    capsys.readouterr()
    assert main(["play", str(rec)]) == 0
    assert "SAME:" in capsys.readouterr().out

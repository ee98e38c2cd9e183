"""Message contracts: every message round-trips; any bad payload raises MessageError and nothing else."""

import json

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas import (ALL_MESSAGES, MESSAGE_FOR_KEY, BaseCommand, BaseState, BehaviorState, EStop, Goal, Keys, MotorBridgeStatus,
                     InitialPose, LaserScan, LocalGrid, LocalizerState, LocalizerStatus, MapOdom, Message, MessageError, Module, NavState, NavStatus, Odometry, Path, PathReason,
                     Pose, Pose2D, ReplanReply, ReplanRequest, SimClock, SimControl, SimTruth, SimWorld,
                     VelocityCommand)
from schemas.export import json_schemas, write_json_schemas

P = Pose(x=1.0, y=-2.0, yaw=0.5)
SAMPLES = [
    LaserScan(stamp=1.5, seq=3, angle_min=-1.57, angle_increment=0.0175, range_min=0.02, range_max=5.6,
              ranges=np.array([1.0, np.nan, np.inf, 0.5], np.float32), intensities=np.ones(4, np.float32)),
    Odometry(stamp=2.0, pose=P, linear=0.3, angular=-0.1),
    Pose2D(pose=P),
    LocalGrid(origin=P, resolution=0.05, size=8.0, points=np.random.default_rng(0).random((50, 2)).astype(np.float32),
              ages=np.zeros(50, np.float32), scan_seq=7),
    Goal(pose=P, tolerance=0.2, id="g1", use_yaw=True),
    Path(poses=np.array([[0, 0, 0], [1, 1, 0.7]], float), goal_id="g1", reason=PathReason.REPLAN),
    ReplanRequest(start=P, goal=P, goal_id="g1", obstacles=np.zeros((3, 2), np.float32)),
    ReplanReply(path=Path(poses=np.zeros((0, 3)), reason=PathReason.NO_PATH, message="blocked"), registered=4),
    VelocityCommand(linear=0.2, angular=0.1, source="GTM", scan_seq=9),
    BaseCommand(linear=0.2, angular=0.1, scan_seq=9, reason="cmd"),
    BaseState(pose=P, linear=0.1, angular=0.0, bumped=True),
    BehaviorState(module=Module.FSTM, previous=Module.GTM, event="E1", reason="front obstacle at 1.8 m",
                  subgoal=Pose(x=1.0, y=0.5), gaps=np.zeros((2, 3), np.float32),
                  path=np.array([[0, 0], [1, 0.5]], np.float32), front_distance=1.8),
    NavStatus(state=NavState.ACTIVE, goal_id="g1", distance_left=3.2),
    EStop(engaged=True, reason="button"),
    MotorBridgeStatus(estopped=True, estop_reason="button", last_reason="estop", watchdog_trips=2,
                      dropped={"stale": 3}, monitor="stop", monitor_scale=0.0, monitor_actions={"stop": 1}),
    SimClock(step=10, lockstep=True, timeouts=1),
    SimTruth(pose=P, step=3, in_collision=False, collisions=0, clearance=0.4,
             obstacles=np.array([[1, 2, 0.3]], np.float32)),
    SimWorld(name="w", boxes=np.zeros((1, 5), np.float32), circles=np.zeros((2, 3), np.float32), start=P, goal=P),
    SimControl(command="start"),
    Pose2D(pose=P, covariance=np.diag([0.01, 0.01, 0.002])),
    InitialPose(pose=P, std_xy=0.5, std_yaw=0.3),
    MapOdom(transform=P),
    LocalizerStatus(state=LocalizerState.LOST, particles=500, std_xy=0.6, match=0.1, beams_used=60),
]


def test_samples_cover_every_message():
    assert {type(m) for m in SAMPLES} == set(ALL_MESSAGES)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    back = type(msg).decode(msg.encode())
    for name in type(msg).model_fields:
        a, b = getattr(msg, name), getattr(back, name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b)
        elif isinstance(a, Message):
            assert a.encode() == b.encode(), name
        else:
            assert a == b, name


def test_arrays_travel_as_raw_bytes_and_decode_without_copy():
    scan = SAMPLES[0]
    wire = msgpack.unpackb(scan.encode(), raw=False)
    assert wire["ranges"] == {"dtype": "<f4", "shape": [4], "data": scan.ranges.tobytes()}
    back = LaserScan.decode(scan.encode())
    assert not back.ranges.flags.writeable  # a view on the payload: frombuffer, no copy


def test_every_key_has_its_message_type():
    k = Keys("robot/r7")
    assert k.scan == "robot/r7/scan" and k.behavior_state == "robot/r7/behavior/state"
    assert k.alive("planner") == "robot/r7/alive/planner"
    for suffix, typ in MESSAGE_FOR_KEY.items():
        assert typ in ALL_MESSAGES, suffix


@pytest.mark.parametrize("payload, why", [
    (b"", "empty"),
    (b"\xc1", "not msgpack"),
    (msgpack.packb([1, 2, 3]), "list"),
    (msgpack.packb({"pose": {"x": "1", "y": 0, "yaw": 0}}), "string for float"),
    (msgpack.packb({"pose": {"x": float("nan"), "y": 0.0, "yaw": 0.0}}), "NaN coordinate"),
    (msgpack.packb({"pose": {"x": 1.0, "y": 0.0, "yaw": 0.0}, "v": 2}), "version"),
    (msgpack.packb({"pose": {"x": 1.0, "y": 0.0, "yaw": 0.0}, "speed": 2}), "unknown field"),
    (msgpack.packb({"pose": {"x": 1.0, "y": 0.0, "yaw": 0.0}, "tolerance": -1.0}), "negative tolerance"),
])
def test_goal_rejections(payload, why):
    with pytest.raises(MessageError):
        Goal.decode(payload)


def _grid_payload(points: dict) -> bytes:
    return msgpack.packb({"origin": {"x": 0.0, "y": 0.0, "yaw": 0.0}, "resolution": 0.05, "size": 8.0,
                          "points": points}, use_bin_type=True)


@pytest.mark.parametrize("points", [
    {"dtype": "<f4", "shape": [2, 2], "data": b"\0" * 12},            # short
    {"dtype": "<f4", "shape": [2, 2], "data": b"\0" * 20},            # long
    {"dtype": "<f8", "shape": [2, 2], "data": b"\0" * 32},            # wrong dtype
    {"dtype": "<f4", "shape": [2, 3], "data": b"\0" * 24},            # wrong shape
    {"dtype": "<f4", "shape": [1, 2], "data": np.array([np.nan, 0], "<f4").tobytes()},  # NaN point
    {"dtype": "<f4", "shape": [2], "data": b"\0" * 8},                # wrong rank
    [1.0, 2.0],                                                       # a list of floats, not bytes
])
def test_array_rejections(points):
    with pytest.raises(MessageError):
        LocalGrid.decode(_grid_payload(points))


def test_scan_ranges_may_hold_nan_and_inf():
    assert np.isnan(LaserScan.decode(SAMPLES[0].encode()).ranges[1])


def test_a_range_float32_cannot_hold_is_refused_not_turned_into_no_return():
    d = msgpack.unpackb(SAMPLES[0].encode(), raw=False)
    d["ranges"] = [1.0, 1e300, 2.0, 0.5]              # finite, but inf once cast to float32
    with pytest.raises(MessageError, match="out of range"):
        LaserScan.decode(msgpack.packb(d, use_bin_type=True))
    d["ranges"] = [1.0, float("inf"), 2.0, 0.5]       # no return stays no return
    assert np.isinf(LaserScan.decode(msgpack.packb(d, use_bin_type=True)).ranges[1])
    with pytest.raises(ValueError, match="out of range"):
        LaserScan(**{**SAMPLES[0].model_dump(), "ranges": np.array([1.0, 1e300, 2.0, 0.5])})


def test_mismatched_intensities_rejected():
    d = msgpack.unpackb(SAMPLES[0].encode(), raw=False)
    d["intensities"] = {"dtype": "<f4", "shape": [2], "data": b"\0" * 8}
    with pytest.raises(MessageError):
        LaserScan.decode(msgpack.packb(d, use_bin_type=True))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_only_ever_raise_message_error(data):
    for typ in ALL_MESSAGES:
        try:
            typ.decode(data)
        except MessageError:
            pass


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8) | st.binary(max_size=16),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["v", "stamp", "seq", "frame", "pose", "ranges", "points", "origin",
                                        "linear", "angular", "module", "state", "poses", "obstacles", "start"]),
                       json_like, max_size=8))
def test_random_maps_only_ever_raise_message_error(fields):
    payload = msgpack.packb(fields, use_bin_type=True)
    for typ in ALL_MESSAGES:
        try:
            typ.decode(payload)
        except MessageError:
            pass


def test_json_schema_export(tmp_path):
    schemas = json_schemas()
    assert set(schemas) == {t.__name__ for t in ALL_MESSAGES}
    grid = schemas["LocalGrid"]
    assert grid["x-zenoh-key"] == "robot/r1/local_map"
    assert grid["properties"]["points"]["properties"]["dtype"] == {"const": "<f4"}
    paths = write_json_schemas(tmp_path)
    assert len(paths) == len(ALL_MESSAGES)
    assert json.loads(paths[0].read_text())["type"] == "object"

"""Inspection helpers: the zenoh-cli codec and the liveliness health check."""

import base64
import json

import msgpack
import numpy as np
import pytest

from schemas import Goal, LaserScan, Pose
from services.runtime.node import Node
from services.runtime.zconfig import ZenohOptions
from zenav import health
from zenav.testing import wait_until
from zenav.zenoh_cli_codec import decode, decode_full, decode_rest, encode


def scan() -> LaserScan:
    return LaserScan(stamp=1.0, seq=4, angle_min=-1.0, angle_increment=0.5, range_min=0.02, range_max=5.6,
                     ranges=np.array([1.0, 2.0, np.inf, 0.5, np.nan], np.float32))


def test_decoder_names_the_type_and_summarises_arrays_under_any_namespace():
    out = json.loads(decode("fleet/a/robot7/scan", scan().encode()))
    assert out["type"] == "LaserScan" and out["seq"] == 4
    assert out["ranges"]["shape"] == [5] and out["ranges"]["min"] == 0.5 and out["ranges"]["max"] == 2.0
    full = json.loads(decode_full("robot/r1/scan", scan().encode()))
    assert len(full["ranges"]) == 5


def test_decoder_shows_foreign_or_bad_payloads_instead_of_failing():
    other = json.loads(decode("robot/r1/scan", msgpack.packb({"hello": 1})))
    assert other["msgpack"] == {"hello": 1} and "error" in other
    junk = json.loads(decode("robot/r1/goal", b"\xc1\xc1"))
    assert "error" in junk and base64.b64decode(junk["base64"]) == b"\xc1\xc1"


def test_encoder_validates_json_as_the_keys_message():
    payload = encode("robot/r1/goal", '{"pose": {"x": 9, "y": 3, "yaw": 0}, "id": "by-hand"}')
    assert Goal.decode(payload).id == "by-hand"
    with pytest.raises(ValueError):
        encode("robot/r1/goal", '{"pose": {"x": "nine"}}')


def test_rest_get_output_is_decoded():
    body = json.dumps([{"key": "robot/r1/goal", "value": base64.b64encode(Goal(pose=Pose(x=1.0), id="g").encode()).decode()}])
    [item] = decode_rest(body)
    assert item["type"] == "Goal" and item["id"] == "g"


def test_health_reports_a_live_service_and_fails_for_a_missing_one(router):
    with Node("planner", zenoh_opts=ZenohOptions(mode="client", connect=[router.endpoint]),
              install_signal_handlers=False) as node:
        node.announce()
        # The token reaches the router asynchronously: healthy within a deadline, not at once.
        wait_until(lambda: health.main(["planner", "--connect", router.endpoint, "-q"]) == 0, 10, "healthy")
        assert health.main(["behavior", "--connect", router.endpoint, "-q", "--timeout", "0.5"]) == 1

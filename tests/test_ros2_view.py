"""zenav view: a Foxglove WebSocket client (the protocol spoken by hand with websockets) subscribes to
/scan and gets the stack's scans, fed through a real router."""

from __future__ import annotations

import asyncio
import json
import struct

import numpy as np
import pytest
import websockets
from mcap_ros2._dynamic import generate_dynamic

from schemas import LaserScan, Keys
from services.ros2_bridge import core
from services.runtime.config import load_config
from zenav.testing import Probe, free_port
from zenav.view import LiveView, attach


async def _get_scan(port: int, publish) -> tuple[dict, bytes]:
    """serverInfo, advertise, subscribe, then a binary message (opcode 1: u32 subscription, u64 log time,
    payload). A subscription the server does not take yet (it can race the advertise under load) is
    sent again with a new id after a second without data."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                  open_timeout=10) as ws:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 20.0
        channel, sub_ids, sent_at = None, [], 0.0
        while loop.time() < deadline:
            publish()
            if channel is not None and loop.time() - sent_at > 1.0:
                sub_ids.append(len(sub_ids) + 7)
                await ws.send(json.dumps({"op": "subscribe",
                                          "subscriptions": [{"id": sub_ids[-1], "channelId": channel["id"]}]}))
                sent_at = loop.time()
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, str):
                op = json.loads(msg)
                if op.get("op") == "advertise":
                    channel = next((c for c in op["channels"] if c["topic"] == "/scan"), channel)
            elif msg[0] == 0x01:
                sub_id, _log_time = struct.unpack_from("<IQ", msg, 1)
                assert sub_id in sub_ids
                return channel, msg[13:]
        raise TimeoutError(f"no scan over the Foxglove WebSocket (channel {channel})")


def test_foxglove_client_subscribes_and_gets_scans(router):
    cfg = load_config()
    view = LiveView(cfg, port=free_port())
    probe = Probe(router.endpoint)
    sub = attach(probe.session, Keys("robot/r1"), view)
    scan = LaserScan(stamp=1.0, angle_min=-1.0, angle_increment=0.02, range_min=0.05, range_max=6.0,
                     ranges=np.linspace(0.5, 3.0, 101, dtype=np.float32))
    try:
        channel, payload = asyncio.run(_get_scan(view.port, lambda: probe.put("scan", scan)))
    finally:
        sub.undeclare()
        probe.close()
        view.close()
    assert channel["encoding"] == "cdr" and channel["schemaName"] == "sensor_msgs/msg/LaserScan"
    assert channel["schemaEncoding"] == "ros2msg"
    name = "sensor_msgs/msg/LaserScan"
    got = generate_dynamic(name, channel["schema"])[name](payload)
    assert np.allclose(got.ranges, scan.ranges) and got.header.frame_id == "laser"


@pytest.mark.integration
def test_zenav_view_beside_zenav_up_realtime_streams_the_simulators_scans(tmp_path):
    """The user's two commands: `zenav up --realtime` in one terminal, `zenav view --connect` in another;
    a Foxglove client gets the simulator's scans from the view."""
    import signal
    import subprocess
    import sys

    from zenav.testing import wait_until

    port, ws_port = free_port(), free_port()
    up = subprocess.Popen([sys.executable, "-m", "zenav.cli", "up", "--realtime", "--port", str(port),
                           "--out", str(tmp_path / "out")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    view = None
    try:
        import socket

        def router_up():
            # `zenav up` writes the credentials, then starts its router: a connection means both are there
            with socket.socket() as sock:
                return sock.connect_ex(("127.0.0.1", port)) == 0
        wait_until(router_up, 60.0, "zenav up's router", poll=0.1)
        lines: list[str] = []
        view = subprocess.Popen([sys.executable, "-m", "zenav.cli", "view", "--connect", f"tcp/127.0.0.1:{port}",
                                 "--ws-port", str(ws_port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        import threading
        threading.Thread(target=lambda: lines.extend(view.stdout), daemon=True).start()
        try:
            wait_until(lambda: any("Foxglove WebSocket on" in ln for ln in lines), 60.0, "zenav view serving")
        except TimeoutError:
            raise AssertionError("zenav view did not start serving:\n" + "".join(lines)[-2000:]) from None
        channel, payload = asyncio.run(_get_scan(ws_port, lambda: None))
        name = "sensor_msgs/msg/LaserScan"
        got = generate_dynamic(name, channel["schema"])[name](payload)
        assert len(got.ranges) == 181          # the default scenario's laser: the paper's 181 beams and np.isfinite(np.asarray(got.ranges)).any()
    finally:
        for p in (view, up):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (view, up):
            if p is not None:
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
    assert view.returncode == 0, "".join(lines)[-2000:]


def test_the_foxglove_layout_and_rviz_config_name_only_topics_zenav_sends():
    """The shipped views refer to topics by name; a renamed topic would leave a panel empty, silently."""
    import re
    from pathlib import Path

    docs = Path(__file__).parents[1] / "docs" / "ros2"
    cfg = load_config().ros2_bridge
    sent = {"/" + t.strip("/") for t in cfg.publish.model_dump().values() if t} | {"/cmd_vel"}
    heard = {"/" + t.strip("/") for t in cfg.subscribe.model_dump().values() if t}
    layout = json.loads((docs / "foxglove-layout.json").read_text())
    text = json.dumps(layout["configById"])
    used = set(re.findall(r'"(/[a-z_/]+?)(?:\.[a-z_.]+)?"', text))
    assert used and used <= sent | heard, used - sent - heard
    assert "/odom" in used and "/scan" in used and "/local_map" in used and "/plan" in used
    rviz = (docs / "zenav.rviz").read_text()
    rviz_topics = set(re.findall(r"Value: (/[a-z_/]+)\s*$", rviz, re.M))
    assert rviz_topics and rviz_topics <= sent | heard, rviz_topics - sent - heard

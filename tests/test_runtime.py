"""The shared runtime: config, zenoh options, stamp matching, and a node that survives bad input."""

import time

import pytest

from schemas import Goal, Pose, VelocityCommand
from services.runtime import ConfigError, StampBuffer, load_config, zenoh_options
from services.runtime.node import Node
from services.runtime.zconfig import DEFAULT_ENDPOINT, ZenohOptions
from zenav.testing import Probe, wait_until


def test_defaults_load_and_user_file_overrides_one_key(tmp_path):
    base = load_config()
    assert base.robot.diameter == 0.5 and base.behavior.front_trigger == 2.0
    f = tmp_path / "mine.yaml"
    f.write_text("behavior:\n  k1: 3.5\n")
    cfg = load_config(f)
    assert cfg.behavior.k1 == 3.5
    assert cfg.behavior.k2 == base.behavior.k2  # untouched keys keep their defaults


def test_set_override_and_errors_name_the_key(tmp_path):
    assert load_config(overrides=["robot.max_linear=0.3"]).robot.max_linear == 0.3
    with pytest.raises(ConfigError, match="behavior.k1x"):
        load_config(overrides=["behavior.k1x=1"])
    with pytest.raises(ConfigError, match="robot.diameter"):
        load_config(overrides=["robot.diameter=-1"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_zenoh_options_from_env_and_flags(monkeypatch):
    monkeypatch.delenv("ZENOH_CONNECT", raising=False)
    monkeypatch.delenv("ZENOH_MODE", raising=False)
    o = zenoh_options()
    assert o.mode == "client" and not o.scouting and not o.shm
    assert DEFAULT_ENDPOINT in o.describe()
    monkeypatch.setenv("ZENOH_CONNECT", "tcp/10.0.0.1:7447,tcp/10.0.0.2:7447")
    monkeypatch.setenv("ZENAV_SCOUTING", "1")
    o = zenoh_options()
    assert o.connect == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"] and o.scouting
    import argparse
    o = zenoh_options(argparse.Namespace(connect=["tcp/127.0.0.1:9"], mode="peer", listen=None, scouting=None,
                                         shm=None, zenoh_config=None))
    assert o.connect == ["tcp/127.0.0.1:9"] and o.mode == "peer"
    with pytest.raises(ValueError, match="mode"):
        ZenohOptions(mode="bogus").to_config()


def test_stamp_buffer_waits_for_coverage_and_interpolates():
    buf = StampBuffer(horizon=1.0)
    buf.add(0.0, 0.0)
    buf.add(0.2, 2.0)
    assert not buf.covers(0.3) and buf.covers(0.2)
    assert buf.at(0.1, lambda a, b, f: a + f * (b - a)) == pytest.approx(1.0)
    assert buf.at(0.2) == 2.0
    for k in range(3, 20):
        buf.add(k * 0.1, float(k))
    assert len(buf) <= 11  # history older than the horizon is dropped
    buf.add(-5.0, 0.0)     # a producer restarted: history starts over
    assert len(buf) == 1


def test_node_drops_bad_messages_and_keeps_serving(router):
    got = []
    with Node("test_node", zenoh_opts=ZenohOptions(mode="client", connect=[router.endpoint], identity="test"),
              install_signal_handlers=False) as node, Probe(router.endpoint) as probe:
        node.subscribe("goal", Goal, got.append)
        node.announce()
        probe.wait_alive("test_node", timeout=10)
        probe.put("goal", b"\x00garbage")
        probe.put("goal", VelocityCommand(linear=1.0, angular=0.0))  # valid msgpack, wrong type
        probe.put("goal", Goal(pose=Pose(x=1.0), id="ok"))
        deadline = time.monotonic() + 10
        node.spin(until=lambda: (got and node.bad_messages["robot/r1/goal"] >= 2) or time.monotonic() > deadline)
        assert [g.id for g in got] == ["ok"]
        assert node.bad_messages["robot/r1/goal"] == 2


def test_sigterm_stops_a_service_within_two_seconds(router, tmp_path):
    from zenav.testing import ServiceProcess

    with Probe(router.endpoint) as probe:
        svc = ServiceProcess("motor_bridge", router.endpoint, log_dir=tmp_path)
        probe.wait_alive("motor_bridge", timeout=30)
        code, took = svc.stop()
        assert code == 0, svc.log()
        assert took < 2.0
        wait_until(lambda: "motor_bridge" not in probe.alive(), 5, "liveliness token to go")


SIGNALLED_SPIN = """
import os, signal, sys, threading, time
from services.runtime.node import Node
from services.runtime.zconfig import ZenohOptions
signal.signal(signal.SIGUSR1, lambda s, f: None)
main = threading.main_thread().ident
def signals():   # other signals interrupt the main thread's waits, then the SIGTERM comes
    t0 = time.monotonic()
    sent = False
    while True:
        signal.pthread_kill(main, signal.SIGUSR1)
        if not sent and time.monotonic() - t0 > 1.0:
            print("sigterm", flush=True)
            os.kill(os.getpid(), signal.SIGTERM)
            sent = True
        time.sleep(0.0003)
with Node("test_node", zenoh_opts=ZenohOptions(mode="client", connect=[sys.argv[1]], identity="test")) as node:
    threading.Thread(target=signals, daemon=True).start()
    node.spin()
"""


def test_sigterm_wakes_a_spin_whose_wait_other_signals_interrupt(router):
    """CPython 3.11's SimpleQueue.get(timeout), once a signal interrupts it, may wait on past its
    timeout until the next put: a quiet service's spin then missed its SIGTERM until the shutdown grace
    killed it (code 1). The handler wakes spin itself, so the stop takes well under a second."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", SIGNALLED_SPIN, router.endpoint], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "sigterm"
        t0 = time.monotonic()
        proc.wait(timeout=10.0)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert proc.returncode == 0, err[-2000:]
    assert took < 1.0, took


def test_stamp_matcher_holds_a_message_until_the_other_stream_reaches_its_stamp():
    from services.runtime import StampMatcher, interpolate_pose

    m = StampMatcher(max_wait=0.25, max_pending=3, interpolate=interpolate_pose)
    assert m.add_secondary(0.0, (0.0, 0.0, 0.0)) == []
    assert m.add_primary(0.1, "scan1") == []                     # odometry at 0.1 not in yet
    assert m.add_secondary(0.2, (0.2, 0.0, 0.0)) == [("scan1", pytest.approx((0.1, 0.0, 0.0)))]
    # A stream that stops: after max_wait of primary time the latest value is used.
    assert m.add_primary(0.3, "scan2") == []
    assert m.add_primary(0.5, "scan3") == []
    assert m.add_primary(0.6, "scan4") == [("scan2", (0.2, 0.0, 0.0))]
    assert m.add_primary(0.7, "a") == [] and m.add_primary(0.72, "b") == [] and m.dropped == 1  # max_pending
    # No secondary value and no fallback: messages that waited too long are dropped, not guessed.
    n = StampMatcher(max_wait=0.1, max_pending=5)
    n.add_primary(0.0, "x")
    assert n.add_primary(0.2, "y") == [] and n.dropped == 1


def test_a_service_stops_within_two_seconds_even_after_its_router_is_gone(tmp_path):
    # compose down may stop the router before a service: no publish or close may then hang the exit.
    from zenav.testing import Router, ServiceProcess

    router = Router().__enter__()
    try:
        with Probe(router.endpoint) as probe:
            svc = ServiceProcess("sensor_sim", router.endpoint, "--realtime", log_dir=tmp_path)
            probe.wait_alive("sensor_sim", timeout=30)
    finally:
        router.__exit__(None, None, None)
    code, took = svc.stop()
    assert took < 2.0, svc.log()
    assert code == 0, svc.log()


HUNG_SHUTDOWN = """
import sys, time
from services.runtime.node import Node
from services.runtime.zconfig import ZenohOptions
with Node("test_node", zenoh_opts=ZenohOptions(mode="client", connect=[sys.argv[1]], identity="test")) as node:
    node.announce()
    print("ready", flush=True)
    node.spin()
    time.sleep(60)          # a shutdown that never finishes (a native call that does not return)
"""


def test_a_shutdown_that_hangs_is_cut_short_with_every_threads_stack_in_the_log(router):
    """SIGTERM, then the process's own shutdown hangs: it still exits SHUTDOWN_GRACE later, code 1, with
    the stacks of its threads on stderr (a stop must be certain, and the hang must say where it was)."""
    import signal
    import subprocess
    import sys

    from services.runtime.node import SHUTDOWN_GRACE

    proc = subprocess.Popen([sys.executable, "-c", HUNG_SHUTDOWN, router.endpoint], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=SHUTDOWN_GRACE + 5.0)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert proc.returncode == 1, err
    assert SHUTDOWN_GRACE - 0.5 <= took <= SHUTDOWN_GRACE + 2.0, took
    # faulthandler's report names the line it hung on: the sleep, line 9 of the script
    assert "Timeout (0:00:03)!" in err and 'File "<string>", line 9' in err, err[-2000:]

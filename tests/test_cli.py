"""The zenav command against real processes: echo, topics, goal, up (Ctrl-C, supervision)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from schemas import keys
from navlib import scenario as scenario_mod
from zenav.run import StackOptions, run_scenario
from zenav.testing import ServiceProcess, free_port

pytestmark = pytest.mark.integration
ZENAV = [sys.executable, "-m", "zenav.cli"]


def zenav(*args, timeout=30):
    return subprocess.run([*ZENAV, *args], capture_output=True, text=True, timeout=timeout)


def test_echo_topics_and_goal_against_a_running_simulator(router, probe, tmp_path):
    probe.record(keys.GOAL)
    with ServiceProcess("sensor_sim", router.endpoint, "--realtime", log_dir=tmp_path):
        probe.wait_alive("sensor_sim")
        out = zenav("echo", "robot/r1/scan", "-n", "2", "--connect", router.endpoint)
        assert out.returncode == 0, out.stderr
        lines = [json.loads(line) for line in out.stdout.splitlines()]
        assert len(lines) == 2 and all(m["type"] == "LaserScan" for m in lines)
        assert lines[0]["ranges"]["shape"] == [181]          # arrays summarised, not dumped
        assert lines[1]["seq"] == lines[0]["seq"] + 1

        out = zenav("topics", "--duration", "1.5", "--connect", router.endpoint)
        assert out.returncode == 0, out.stderr
        rows = {line.split()[0]: line.split() for line in out.stdout.splitlines()[1:] if line.startswith("robot/")}
        assert 7.0 < float(rows["robot/r1/scan"][2]) < 13.0   # the 10 Hz laser
        assert "sensor_sim" in out.stdout.splitlines()[-1]

        out = zenav("goal", "4", "2.5", "1.57", "--id", "g7", "--connect", router.endpoint)
        assert out.returncode == 0, out.stderr
        goal = probe.wait_for(keys.GOAL, lambda g: g.id == "g7", timeout=10)
        assert (goal.pose.x, goal.pose.y, goal.pose.yaw) == (4.0, 2.5, 1.57)


def test_up_stops_everything_within_two_seconds_on_ctrl_c(tmp_path):
    port = free_port()
    proc = subprocess.Popen([*ZENAV, "up", "--realtime", "--port", str(port), "--out", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        for line in proc.stdout:      # wait until the robot is driving
            if "GTM" in line or time.monotonic() > deadline:
                break
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(10)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 130
    assert took < 2.0 + 1.0, took  # the stop itself, plus writing the summary and the picture
    leftovers = subprocess.run(["pgrep", "-f", f"--connect tcp/127.0.0.1:{port}"], capture_output=True, text=True)
    assert leftovers.stdout.strip() == "", "service processes left running"


def test_a_crashed_service_is_reported_and_restarted(tmp_path):
    killed = {}

    def kill_local_map_once(truth, state, status, sup):
        if truth is not None and truth.stamp > 3.0 and not killed:
            killed["pid"] = sup.children["local_map"].proc.pid
            os.kill(killed["pid"], signal.SIGKILL)

    result = run_scenario(scenario_mod.load("default"),
                          StackOptions(port=free_port(), log_dir=Path(tmp_path)), progress=kill_local_map_once)
    assert killed, "the run ended before the service could be killed"
    assert any(r.startswith("local_map exited") and "restarting" in r for r in result.restarts), result.restarts
    assert result.success, result.reason
    assert result.collisions == 0


def test_a_tool_with_no_router_says_so_without_a_traceback(capsys):
    """`zenav echo/view/goal` against an endpoint where nothing listens: one line naming the endpoint and
    what to do, exit 1 (not a zenoh traceback)."""
    from zenav.cli import main
    from zenav.testing import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    for argv in (["echo", "scan", "--connect", endpoint, "--count", "1"],
                 ["view", "--connect", endpoint, "--ws-port", str(free_port()), "--duration", "1"]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert f"cannot reach a Zenoh router at {endpoint}" in err and "Traceback" not in err, err


def test_estop_with_no_router_still_engages_in_the_journal(capsys):
    """`zenav estop` when the stack's router is down: the stop is written to this machine's journal (the
    next motor_bridge starts engaged), not lost with an error; release works the same way."""
    from schemas import Keys, robot_namespace
    from services.runtime.state_store import StateStore
    from zenav.cli import main
    from zenav.testing import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    store = StateStore(Keys(robot_namespace(None)).robot)
    assert main(["estop", "--connect", endpoint, "--reason", "test"]) == 0
    assert "ENGAGED in this machine's e-stop journal" in capsys.readouterr().out
    assert store.get("estop")["engaged"] is True
    assert main(["estop", "--release", "--connect", endpoint]) == 0
    assert store.get("estop")["engaged"] is False

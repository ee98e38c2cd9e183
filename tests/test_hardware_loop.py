"""Integration: the real hardware drivers as service processes, against the byte-level emulators.

1. ``services.hokuyo`` on an emulated URG-04LX (a pty, like /dev/ttyACM0) publishes the scan sensor_sim
   publishes for the same pose, and stops the sensor (QT) when it is told to stop.
2. The full loop: the rig process hosts the default scenario's world, an emulated Pioneer and an emulated
   URG; hokuyo, motor_bridge (p2os backend), local_map, planner, behavior and localizer run as real
   processes; the emulated URG is the only laser, the Pioneer's wheels are the only motion and the
   localizer's pose the only pose. The robot must reach the goal.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from schemas import Goal, LaserScan, NavState, Pose, keys
from services.runtime import load_config
from navlib import scenario as scenario_mod
from zenav.emulators import EmulatorLoop, PtyLink, UrgEmulator, UrgModel, world_ranges
from zenav.testing import ServiceProcess, wait_until

pytestmark = pytest.mark.integration


def test_hokuyo_service_publishes_sensor_sims_scan_and_stops_the_sensor(router, probe, tmp_path):
    from services.sensor_sim.core import Simulation

    sc = scenario_mod.load("default")
    sc = sc.model_copy(update={"laser": scenario_mod.Laser(profile="urg04lx")})
    sim = Simulation(sc, load_config())
    want = sim.scan().ranges
    profile = sc.laser.model
    emu = UrgEmulator(world_ranges(sim.world, UrgModel(), lambda now: sim.pose))
    link = PtyLink(emu, tmp_path / "ttyACM0", 1_000_000)
    probe.record(keys.SCAN)
    try:
        with EmulatorLoop([link]) as loop:
            with ServiceProcess("hokuyo", router.endpoint, "--port", link.path, "--mount", "0.1,0,0",
                                log_dir=tmp_path) as svc:
                scan: LaserScan = probe.wait_for(keys.SCAN, lambda m: m.seq >= 2, timeout=20)
                now = time.monotonic()
                assert svc.alive, svc.log()
                svc.stop()
                assert svc.proc.returncode == 0, svc.log()
                wait_until(lambda: emu.commands and emu.commands[-1] == "QT", 3.0, "QT from the stopping driver")
                with loop.lock:
                    assert emu.stream is None
    finally:
        sim.close()
    assert scan.angle_min == pytest.approx(profile.angle_min, abs=1e-9)
    assert scan.angle_increment == pytest.approx(profile.angle_increment, rel=1e-12)
    assert (scan.range_min, scan.range_max, scan.scan_time) == (0.02, 5.6, pytest.approx(0.1))
    assert scan.sensor_pose.x == pytest.approx(0.1)
    assert 0.0 < now - scan.stamp < 2.0                    # host monotonic time, like motor_bridge's odom
    have = np.asarray(scan.ranges)
    assert np.array_equal(np.isfinite(have), np.isfinite(want))
    ok = np.isfinite(want)
    assert np.max(np.abs(have[ok] - want[ok])) <= 0.001


@pytest.mark.timeout(150)
def test_full_loop_drives_the_emulated_pioneer_to_the_goal(router, probe, tmp_path):
    """As on a robot: the rig publishes no pose; the localizer's, from the URG and the wheels, is all."""
    sc = scenario_mod.load("default")
    ready_file = tmp_path / "rig.json"
    rig_log = open(tmp_path / "rig.log", "wb")
    rig = subprocess.Popen(
        [sys.executable, "-m", "zenav.emulators.rig", "--scenario", "default", "--connect", router.endpoint,
         "--publish", "--urg", f"pty:{tmp_path / 'ttyACM0'}", "--pioneer", f"pty:{tmp_path / 'ttyUSB0'}",
         "--ready-file", str(ready_file), "--set", "sim.pose_source=none"],
        stdout=rig_log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    procs: list[ServiceProcess] = []
    try:
        wait_until(ready_file.exists, 30, "the rig's devices")
        urls = json.loads(ready_file.read_text())
        probe.record(keys.NAV_STATUS)
        probe.record(keys.SIM_TRUTH)
        probe.record(keys.SCAN)
        probe.record(keys.ODOM)
        procs = [
            ServiceProcess("hokuyo", router.endpoint, "--port", urls["urg"], log_dir=tmp_path),
            ServiceProcess("motor_bridge", router.endpoint, "--set", "motor_bridge.backend=p2os",
                           "--port", urls["pioneer"], log_dir=tmp_path),
            ServiceProcess("local_map", router.endpoint, log_dir=tmp_path),
            ServiceProcess("planner", router.endpoint, "--scenario", "default", log_dir=tmp_path),
            ServiceProcess("behavior", router.endpoint, log_dir=tmp_path),
            ServiceProcess("localizer", router.endpoint, "--scenario", "default", log_dir=tmp_path),
        ]
        probe.record(keys.POSE)
        probe.wait_alive(*(p.name for p in procs), timeout=60)
        probe.wait_for(keys.SCAN, timeout=20)
        probe.wait_for(keys.ODOM, timeout=20)
        gx, gy, gyaw = sc.goal.pose
        goal = Goal(pose=Pose(x=gx, y=gy, yaw=gyaw), tolerance=sc.goal.tolerance, id="hw-goal")

        def accepted() -> bool:
            # A goal is an event: re-send it until behavior reports working on it.
            if any(s.goal_id == "hw-goal" for s in probe.got(keys.NAV_STATUS)):
                return True
            probe.put(keys.GOAL, goal)
            return False

        wait_until(accepted, 30, "behavior to take the goal", poll=0.5)
        final = probe.wait_for(keys.NAV_STATUS, lambda s: s.goal_id == "hw-goal" and
                               s.state in (NavState.SUCCEEDED, NavState.FAILED), timeout=100)
        truths = probe.got(keys.SIM_TRUTH)
        for p in procs:
            assert p.alive, f"{p.name} died:\n{p.log()}"
    finally:
        for p in procs:
            p.stop()
        rig.send_signal(signal.SIGTERM)
        try:
            rig.wait(10)
        except subprocess.TimeoutExpired:
            rig.kill()
        rig_log.close()
    logs = "\n".join(f"--- {p.name}\n{p.log()[-2000:]}" for p in procs)
    assert final.state == NavState.SUCCEEDED, f"{final}\n{logs}"
    end = truths[-1].pose
    assert math.hypot(end.x - gx, end.y - gy) <= sc.goal.tolerance + 0.1
    assert max(t.collisions for t in truths) == 0, "the emulated Pioneer stalled against an obstacle"
    assert min(t.clearance for t in truths) > 0.0
    poses = probe.got(keys.POSE)
    assert poses and all(p.covariance is not None for p in poses)       # only the localizer's

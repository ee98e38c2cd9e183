"""Integration: real service processes over an in-process router on 127.0.0.1 (multicast off)."""

import math
import time

import numpy as np
import pytest

from schemas import (MESSAGE_FOR_KEY, BaseState, Goal, LaserScan, Odometry, Pose, SimClock, VelocityCommand, keys)
from navlib import scenario as scenario_mod
from zenav.run import StackOptions, run_scenario
from zenav.testing import ServiceProcess, free_port, wait_until

pytestmark = pytest.mark.integration


def wall_scan(seq: int, stamp: float, distance: float) -> LaserScan:
    """A 180 deg scan of a wall across the front at ``distance`` (x = distance in the laser frame)."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(angles) > 1e-6, distance / np.cos(angles), np.inf)
    r[r > 5.6] = np.inf
    return LaserScan(stamp=stamp, seq=seq, angle_min=-math.pi / 2, angle_increment=math.pi / 180, range_min=0.02,
                     range_max=5.6, ranges=r.astype(np.float32))


def test_local_map_alone_answers_scripted_scans(router, probe, tmp_path):
    probe.record(keys.LOCAL_MAP)
    with ServiceProcess("local_map", router.endpoint, log_dir=tmp_path) as svc:
        probe.wait_alive("local_map")
        for k in range(3):
            t = 0.1 * k
            # The robot drives 0.1 m per scan toward a wall 2.0 m from the start.
            probe.put(keys.ODOM, Odometry(stamp=t, pose=Pose(x=0.1 * k)))
            probe.put(keys.SCAN, wall_scan(k, t, 2.0 - 0.1 * k))
        grid = probe.wait_for(keys.LOCAL_MAP, lambda g: g.scan_seq == 2, timeout=10)
        assert grid.origin.x == pytest.approx(0.2)
        pts = np.asarray(grid.points)
        ahead = pts[np.abs(pts[:, 1]) < 0.5]
        assert len(ahead) > 5
        # The wall is 1.8 m ahead of the robot now, whichever scan a point came from (update step).
        assert np.all(np.abs(ahead[:, 0] - 1.8) < 0.06), ahead[:, 0]
        assert svc.alive, svc.log()


def test_motor_bridge_stops_the_base_when_commands_stop(router, probe, tmp_path):
    probe.record(keys.BASE_CMD)
    probe.record(keys.ODOM)
    with ServiceProcess("motor_bridge", router.endpoint, "--watchdog-clock", "base", log_dir=tmp_path) as svc:
        probe.wait_alive("motor_bridge")
        probe.put(keys.BASE_STATE, BaseState(stamp=10.0, pose=Pose()))
        probe.wait_for(keys.ODOM, lambda o: o.stamp == 10.0, timeout=10)   # the base's clock is known
        probe.put(keys.SCAN, wall_scan(0, 10.0, 4.0))           # the collision monitor sees free space
        probe.put(keys.CMD_VEL, VelocityCommand(stamp=10.0, linear=0.4, angular=0.0, scan_seq=1))
        first = probe.wait_for(keys.BASE_CMD, lambda c: c.scan_seq == 1, timeout=10)
        assert first.linear > 0
        # The base keeps reporting; no command comes for more than the 0.2 s watchdog.
        for k in range(1, 8):
            probe.put(keys.BASE_STATE, BaseState(stamp=10.0 + 0.1 * k, pose=Pose(x=0.04 * k), linear=0.4))
        stop = probe.wait_for(keys.BASE_CMD, lambda c: c.reason == "watchdog", timeout=10)
        assert stop.linear == 0.0 and stop.angular == 0.0
        assert stop.stamp == pytest.approx(10.3)   # tripped by the base's own clock, not the wall's
        odom = probe.wait_for(keys.ODOM, lambda o: o.stamp == pytest.approx(10.7), timeout=10)
        assert odom.pose.x == pytest.approx(0.28)
        assert svc.alive, svc.log()


def test_motor_bridge_on_the_receive_clock_warns_a_lockstep_simulator(router, probe, tmp_path):
    """The watchdog's clock must match the simulator's mode; the mismatch is said once, not guessed."""
    probe.record(keys.MOTOR_BRIDGE_STATUS)

    def two_more_statuses():                 # what was put before them has been read (0.5 s apart)
        n = len(probe.got(keys.MOTOR_BRIDGE_STATUS))
        wait_until(lambda: len(probe.got(keys.MOTOR_BRIDGE_STATUS)) >= n + 2, 10.0, "two more statuses")

    for args, warned in (((), 1), (("--watchdog-clock", "base"), 0)):
        with ServiceProcess("motor_bridge", router.endpoint, *args, log_dir=tmp_path / str(warned)) as svc:
            probe.wait_alive("motor_bridge")
            probe.put(keys.SIM_CLOCK, SimClock(stamp=0.0, step=0, lockstep=False))   # realtime: no word
            two_more_statuses()
            assert "--watchdog-clock base" not in svc.log()
            for k in range(1, 4):
                probe.put(keys.SIM_CLOCK, SimClock(stamp=0.1 * k, step=k, lockstep=True))
            two_more_statuses()
            assert svc.log().count("--watchdog-clock base") == warned, svc.log()
            assert svc.alive


def test_garbage_on_every_key_leaves_every_service_alive(router, probe, tmp_path):
    names = ("sensor_sim", "motor_bridge", "local_map", "planner", "behavior")
    procs = [ServiceProcess(n, router.endpoint, *(("--scenario", "default") if n in ("sensor_sim", "planner") else ()),
                            log_dir=tmp_path) for n in names]
    try:
        probe.wait_alive(*names, timeout=60)
        probe.record(keys.PLAN)
        probe.record(keys.SCAN)
        garbage = [b"", b"\xc1\xc1", b"\x93\x01\x02\x03", b"\x81\xa1v\x02", Goal(pose=Pose()).encode()[:-3]]
        for suffix, typ in MESSAGE_FOR_KEY.items():
            for g in garbage:
                probe.put(suffix, g)
            if typ is not Goal:
                probe.put(suffix, Goal(pose=Pose(x=1.0), id="wrong-type").encode())  # valid msgpack, wrong type
        for g in garbage:  # and the queryable gets garbage requests: each is answered with an error that
            # ends the query before its timeout
            t0 = time.monotonic()
            replies = list(probe.session.get(probe.keys.key(keys.PLANNER_REPLAN), payload=g, timeout=5.0))
            assert len(replies) == 1 and replies[0].err is not None and time.monotonic() - t0 < 4.0, g
        # Everyone still up, and still doing their job: scans flow, a real goal gets a real plan.
        before = len(probe.got(keys.SCAN))
        wait_until(lambda: len(probe.got(keys.SCAN)) > before + 3, 10, "scans after the garbage")
        probe.put(keys.GOAL, Goal(pose=Pose(x=9.0, y=3.0), id="real"))
        plan = probe.wait_for(keys.PLAN, lambda p: p.goal_id == "real", timeout=20)
        assert plan.ok
        assert set(names) <= probe.alive()
        for p in procs:
            assert p.alive, p.log()
            assert "dropped bad message" in p.log(), p.name
    finally:
        for p in procs:
            p.stop()


@pytest.fixture(scope="module")
def default_runs(tmp_path_factory):
    """The default scenario twice on the same seed, as `make demo` runs it: lockstep, `realistic` (every
    error model on: drifting odometry, a base and a laser that take time)."""
    scen = scenario_mod.load("default")
    runs = []
    for i in range(2):
        opts = StackOptions(mode="lockstep", port=free_port(), conditions="realistic",
                            log_dir=tmp_path_factory.mktemp(f"run{i}"))
        runs.append(run_scenario(scen, opts))
    return scen, runs


def test_full_stack_lockstep_reaches_the_goal_without_collision(default_runs):
    scen, (run, _) = default_runs
    assert run.success, run.reason
    assert run.collisions == 0
    assert run.lockstep_timeouts == 0
    end = np.array(run.trajectory[-1][1:3])
    assert np.hypot(*(end - scen.goal.pose[:2])) <= scen.goal.tolerance + 0.05
    assert run.min_clearance > 0.0


def test_two_lockstep_runs_give_the_same_trajectory(default_runs):
    _, (a, b) = default_runs
    assert a.success and b.success
    assert a.lockstep_timeouts == b.lockstep_timeouts == 0     # every step answered: no wall clock in the run
    ta, tb = np.array(a.trajectory), np.array(b.trajectory)
    assert ta.shape == tb.shape and len(ta) > 50
    np.testing.assert_array_equal(ta, tb)

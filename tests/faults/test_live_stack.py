"""Faults and fuzz against one running realtime stack (five real services, started once for the module):

1. navigation with faults on the way: behavior frozen (SIGSTOP) for 1 s, then local_map frozen, then
   local_map killed and restarted, then motor_bridge killed and restarted, then motor_bridge frozen,
   then the planner frozen (the robot drives on), then sensor_sim
   frozen (the world with it: on waking the base is at rest at once), then the router restarted, then odometry and scans with jumping
   stamps injected: each time the base stands still within the stop bound (the router's: sensor_sim's own
   watchdog), then the robot drives on and reaches the goal with no contact;
2. a live fuzz of every subscribed key and the replan queryable (ZENAV_LIVE_FUZZ per key, default 1,000;
   bench/bench_fuzz.py runs 100,000): no crash, bad messages counted, memory bounded, nothing non-finite
   or out of the profile's limits reaches the base.
"""

import math
import os
import signal
import threading
import time

import pytest

from schemas import BaseCommand, Goal, NavState, NavStatus, Pose, SimTruth, keys
from services.runtime import load_config
from zenav.fuzz import fuzz_stack, rss_mb
from zenav.testing import Probe, Router, ServiceProcess, wait_until

pytestmark = pytest.mark.integration

N = int(os.environ.get("ZENAV_LIVE_FUZZ", "1000"))
NAMES = ("sensor_sim", "motor_bridge", "local_map", "planner", "behavior")
STOP_BOUND = 0.25 + 0.1     # s: the 250 ms stop, plus this test's 20 ms sampling and a loaded machine


def start(name, endpoint, log_dir):
    args = {"sensor_sim": ("--scenario", "default", "--realtime"), "planner": ("--scenario", "default")}
    # Its own state dir: the fuzz may engage the e-stop, which must not outlive this module.
    return ServiceProcess(name, endpoint, *args.get(name, ()), log_dir=log_dir,
                          env={"ZENAV_STATE_DIR": str(log_dir / "state")})


class Stack:
    def __init__(self, log_dir):
        self.log_dir = log_dir
        self.router = Router().__enter__()
        self.probe = Probe(self.router.endpoint)
        self.procs = {n: start(n, self.router.endpoint, log_dir) for n in NAMES}

    def restart_router(self, outage: float) -> None:
        """The router goes away for ``outage`` seconds and comes back on the same port."""
        port = self.router.port
        self.probe.close()
        self.router.__exit__(None, None, None)
        time.sleep(outage)                     # the outage itself
        self.router = Router(port).__enter__()
        self.probe = Probe(self.router.endpoint)

    def close(self) -> None:
        for p in self.procs.values():
            if p.proc.poll() is None:
                p.proc.send_signal(signal.SIGCONT)
            p.stop()
        self.probe.close()
        self.router.__exit__(None, None, None)


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    st = Stack(tmp_path_factory.mktemp("live"))
    try:
        st.probe.wait_alive(*NAMES, timeout=90)
        yield st
    finally:
        st.close()


class Truths:
    """sim/truth with the wall time each arrived."""

    def __init__(self, probe):
        self.rows: list[tuple[float, SimTruth]] = []
        self.lock = threading.Lock()

        def on(sample):
            msg = SimTruth.decode(sample.payload.to_bytes())
            with self.lock:
                self.rows.append((time.monotonic(), msg))
        self.sub = probe.session.declare_subscriber(probe.keys.key(keys.SIM_TRUTH), on)

    def since(self, t0):
        with self.lock:
            return [m for t, m in self.rows if t >= t0]

    def stopped_after(self, t0) -> float | None:
        with self.lock:
            return next((t - t0 for t, m in self.rows if t >= t0 and m.linear == 0.0 and m.angular == 0.0), None)


def test_navigation_survives_frozen_and_killed_services(stack):
    router, probe, procs, log_dir = stack.router, stack.probe, stack.procs, stack.log_dir
    probe.record(keys.NAV_STATUS, NavStatus)
    truths = Truths(probe)
    goal = Goal(pose=Pose(x=9.0, y=3.0), tolerance=0.3, id="faults")
    probe.put(keys.GOAL, goal)
    watchdog = load_config().sim.base_watchdog
    for victim, sig in (("behavior", signal.SIGSTOP), ("local_map", signal.SIGSTOP), ("local_map", signal.SIGKILL),
                        ("motor_bridge", signal.SIGKILL), ("motor_bridge", signal.SIGSTOP)):
        fault = f"{victim} {signal.Signals(sig).name}"
        wait_until(lambda: (r := truths.since(time.monotonic() - 0.1)) and r[-1].linear > 0.15, 30,
                   f"the robot driving before {fault}")
        t0 = time.monotonic()
        procs[victim].proc.send_signal(sig)
        stopped = wait_until(lambda: truths.stopped_after(t0), 5, f"the base at rest after {fault}")
        # Without motor_bridge nothing reaches the base: the simulated base's own watchdog stops it.
        bound = STOP_BOUND if victim != "motor_bridge" else watchdog + 0.15
        print(f"fault {fault}: base at rest {stopped * 1e3:.0f} ms after it (bound {bound * 1e3:.0f} ms)")
        assert stopped <= bound, (fault, stopped)
        time.sleep(1.0)                        # the fault lasts a second (this is the fault, not a wait)
        if sig == signal.SIGKILL:
            procs[victim].stop()
            procs[victim] = start(victim, router.endpoint, log_dir)
        else:
            procs[victim].proc.send_signal(signal.SIGCONT)
    # The planner frozen: nothing waits on it while driving (a replan would time out and be retried).
    wait_until(lambda: (r := truths.since(time.monotonic() - 0.1)) and r[-1].linear > 0.15, 30,
               "the robot driving before the planner's freeze")
    procs["planner"].proc.send_signal(signal.SIGSTOP)
    t0 = time.monotonic()
    time.sleep(1.0)                            # the fault lasts a second
    procs["planner"].proc.send_signal(signal.SIGCONT)
    moving = [m for m in truths.since(t0) if m.linear > 0.05]
    print(f"fault planner: {len(moving)} moving truth rows during its 1 s freeze")
    assert moving, "the robot stopped because the planner froze"
    # The simulator frozen (the world stands still with it): motor_bridge's watchdog stops the base
    # meanwhile, so on waking the base is at rest within the bound, having gone at most that far.
    wait_until(lambda: (r := truths.since(time.monotonic() - 0.1)) and r[-1].linear > 0.15, 30,
               "the robot driving before sensor_sim's freeze")
    before = truths.since(0)[-1]
    procs["sensor_sim"].proc.send_signal(signal.SIGSTOP)
    time.sleep(1.0)
    t0 = time.monotonic()
    procs["sensor_sim"].proc.send_signal(signal.SIGCONT)
    stopped = wait_until(lambda: truths.stopped_after(t0), 5, "the base at rest after sensor_sim's freeze")
    rest = next(m for m in truths.since(t0) if m.linear == 0.0 and m.angular == 0.0)
    print(f"fault sensor_sim: base at rest {stopped * 1e3:.0f} ms after waking, "
          f"{rest.stamp - before.stamp:.2f} s of sim time after the freeze")
    assert stopped <= STOP_BOUND, stopped
    assert rest.stamp - before.stamp <= STOP_BOUND + load_config().sim.base_watchdog
    # The router: everyone loses everyone; the simulated base stops by its own watchdog.
    wait_until(lambda: (r := truths.since(time.monotonic() - 0.1)) and r[-1].linear > 0.15, 30,
               "the robot driving before the router's restart")
    x_before = truths.since(0)[-1].pose.x
    truths.sub.undeclare()
    collisions = truths.since(0)[-1].collisions
    stack.restart_router(outage=1.0)
    probe = stack.probe
    probe.record(keys.NAV_STATUS, NavStatus)
    truths = Truths(probe)
    first = wait_until(lambda: truths.since(0), 30, "ground truth through the new router")[0]
    assert first.pose.x - x_before < 0.5 * (load_config().sim.base_watchdog + 0.5)   # it did not drive on
    # Stamps that jump: odometry far in the future, scans stamped 0 and 1e12 (a clock gone wrong). local_map
    # refuses the scans off odometry's clock and follows the next good odometry; navigation goes on.
    wait_until(lambda: (r := truths.since(time.monotonic() - 0.1)) and r[-1].linear > 0.1, 30, "driving again")
    from schemas import Odometry

    from test_stack import wall_scan
    for k in range(3):
        probe.put(keys.ODOM, Odometry(stamp=1e6 + k, pose=Pose(x=50.0)))
        probe.put(keys.SCAN, wall_scan(10**6 + k, 0.0, 0.3))
        probe.put(keys.SCAN, wall_scan(2 * 10**6 + k, 1e12, 0.3))
    done = probe.wait_for(keys.NAV_STATUS, lambda s: s.goal_id == "faults" and s.state in
                          (NavState.SUCCEEDED, NavState.FAILED), timeout=90)
    assert done.state == NavState.SUCCEEDED, done.message
    assert collisions == 0 and truths.since(0)[-1].collisions == 0
    truths.sub.undeclare()


def test_live_fuzz_every_key(stack):
    probe, procs = stack.probe, stack.procs
    robot = load_config().robot
    probe.record(keys.BASE_CMD, BaseCommand)
    probe.record(keys.SIM_TRUTH, SimTruth)
    before = {n: rss_mb(p.proc.pid) for n, p in procs.items()}
    sent = fuzz_stack(probe, N)
    probe.wait_alive(*NAMES, timeout=20)               # all still serving after the storm
    after = {n: rss_mb(p.proc.pid) for n, p in procs.items()}
    for n, p in procs.items():
        assert p.alive, p.log()
        assert after[n] - before[n] < 60.0, (n, before[n], after[n])
    for c in (c for c in probe.got(keys.BASE_CMD) if c.reason):       # the fuzzer's own carry no reason
        assert math.isfinite(c.linear) and math.isfinite(c.angular)
        assert robot.min_linear - 1e-9 <= c.linear <= robot.max_linear + 1e-9, c
        assert abs(c.angular) <= robot.max_angular + 1e-9, c
    for t in probe.got(keys.SIM_TRUTH):                                # what the base actually did
        assert t.linear <= robot.max_linear + 1e-9 and abs(t.angular) <= robot.max_angular + 1e-9, t
    assert sum(sent.values()) >= N * 11
    for n, p in procs.items():
        p.stop()
        if n != "sensor_sim":
            assert "dropped bad messages" in p.log(), n

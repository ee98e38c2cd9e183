"""Integration (issue 10): the real sensor_sim process under `realistic` over an in-process router.

The probe plays the pipeline: it answers every scan with a base/cmd (lockstep), and checks what reaches
the wire: scans stamped at their measurement time, one laser latency before the state published with
them; base/state reporting what the wheels did (a lagging speed), odometry drifting off the truth; pose
from the noisy localizer, stamped earlier than it is delivered."""

import pytest

from schemas import BaseCommand, BaseState, LaserScan, Pose2D, SimTruth, keys
from services.runtime.config import load_config
from zenav.testing import ServiceProcess, wait_until

pytestmark = pytest.mark.integration


def test_sensor_sim_under_realistic_conditions(router, probe, tmp_path):
    cfg = load_config(overrides=["sim.conditions=realistic"])
    latency = cfg.sim.laser.latency
    for key, typ in ((keys.SCAN, LaserScan), (keys.BASE_STATE, BaseState), (keys.POSE, Pose2D),
                     (keys.SIM_TRUTH, SimTruth)):
        probe.record(key, typ)
    args = ("--scenario", "default", "--lockstep", "--autostart", "--set", "sim.conditions=realistic")
    with ServiceProcess("sensor_sim", router.endpoint, *args, log_dir=tmp_path) as svc:
        probe.wait_alive("sensor_sim")
        answered = set()

        def answer_all() -> bool:
            for scan in probe.got(keys.SCAN):
                if scan.seq not in answered:
                    answered.add(scan.seq)
                    probe.put(keys.BASE_CMD, BaseCommand(stamp=scan.stamp, linear=0.4, angular=0.0,
                                                         scan_seq=scan.seq))
            return len(answered) >= 30

        wait_until(answer_all, timeout=60, what="30 lockstep steps")
        assert svc.alive, svc.log()
        scans = {s.seq: s for s in probe.got(keys.SCAN)}
        truth = probe.got(keys.SIM_TRUTH)
        truth_at = {round(t.stamp, 6) for t in truth}
        # Each scan is stamped one latency before the simulator time it was published at.
        for seq in range(1, 25):
            assert round(scans[seq].stamp + latency, 6) in truth_at, (seq, scans[seq].stamp)
        assert scans[10].stamp == pytest.approx(scans[9].stamp + 0.1)
        # base/state says what the wheels did: the commanded 0.4 m/s is reached only over time.
        states = sorted(probe.got(keys.BASE_STATE), key=lambda s: s.stamp)
        moving = [s for s in states if s.linear > 0]
        assert moving and moving[0].linear < 0.2
        assert states[-1].linear == pytest.approx(0.4, abs=0.02)
        # Odometry is the wheels' own account: no longer the truth relative to the start.
        last_truth = max(truth, key=lambda t: t.stamp)
        last_state = max(states, key=lambda s: s.stamp)
        start_x = 1.0          # default scenario's start (1, 3, 0)
        assert last_state.pose.x != pytest.approx(last_truth.pose.x - start_x, abs=1e-6)
        assert last_state.pose.x == pytest.approx(last_truth.pose.x - start_x, abs=0.05)
        # The pose is a localizer's: off the truth, and stamped before it is delivered.
        poses = probe.got(keys.POSE)
        assert poses and all(p.stamp <= last_truth.stamp for p in poses)
        late = max(poses, key=lambda p: p.stamp)
        assert late.stamp < last_truth.stamp

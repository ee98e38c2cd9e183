"""Faults: a service killed mid-run is restarted and navigation resumes (behavior gets its goal back
from the journal); a restarted simulator is not a success; no contact either way."""

import signal

import pytest

from navlib import scenario as scenario_mod
from schemas import Pose, SimTruth
from zenav.run import Recorder, StackOptions, run_scenario
from zenav.testing import free_port

pytestmark = pytest.mark.integration


def run_killing(service: str, log_dir, wall_limit: float):
    """The default scenario in lockstep with ``service`` SIGKILLed once 3 s of sim time have passed (the
    launcher's supervisor restarts it); the run's result, after checking the kill happened."""
    killed = {"at": None}

    def progress(truth, state, status, sup):
        if killed["at"] is None and truth is not None and truth.stamp > 3.0:
            sup.children[service].proc.send_signal(signal.SIGKILL)
            killed["at"] = truth.stamp

    opts = StackOptions(mode="lockstep", port=free_port(), log_dir=log_dir, wall_limit=wall_limit)
    result = run_scenario(scenario_mod.load("default"), opts, progress=progress)
    assert killed["at"] is not None, "the run ended before the kill"
    assert any(f"{service} exited" in r for r in result.restarts), result.restarts
    return result


def test_behavior_killed_mid_run_resumes_its_goal(tmp_path):
    result = run_killing("behavior", tmp_path / "logs", 150)
    assert result.collisions == 0
    assert result.success, result.reason
    log = (tmp_path / "logs" / "behavior.log").read_text()
    assert "resuming goal" in log and "resumed with a new plan" in log


def test_sensor_sim_killed_mid_run_is_a_failed_run_with_its_reason(tmp_path):
    """The simulator SIGKILLed: the supervisor restarts it, its world starts again at t = 0 and the
    launcher ends the run FAILED with the reason, never as a success (no contact either)."""
    result = run_killing("sensor_sim", tmp_path / "logs", 120)
    assert not result.success
    assert "the simulator restarted" in result.reason, result.reason
    assert result.collisions == 0


class _Session:
    def declare_subscriber(self, key, cb):
        self.__dict__.setdefault("cbs", {})[key] = cb
        return self

    def undeclare(self):
        pass


class _Sample:
    def __init__(self, key, msg):
        self.key_expr = key
        self.payload = self

        self._b = msg.encode()

    def to_bytes(self):
        return self._b


def test_the_launcher_notices_a_restarted_simulator():
    from schemas import Keys

    s = _Session()
    rec = Recorder(s, Keys("robot/r1"))
    truth_cb = s.cbs["robot/r1/sim/truth"]
    for step in (0, 0, 1, 2, 3):                 # held at 0 (republished), then running
        truth_cb(_Sample("robot/r1/sim/truth", SimTruth(stamp=0.1 * step, step=step, pose=Pose())))
    assert rec.world_resets == []
    truth_cb(_Sample("robot/r1/sim/truth", SimTruth(stamp=0.0, step=0, pose=Pose())))
    assert rec.world_resets and "restarted" in rec.world_resets[0]

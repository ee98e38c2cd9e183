"""Fault: the launcher dies. Its services and its router die with it (and so the robot stops), whether it
was told to stop (SIGTERM: `timeout`, a cancelled CI job) or killed outright (SIGKILL: no handler runs at
all)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from zenav.testing import free_port, wait_until

pytestmark = pytest.mark.integration

SERVICES = ("planner", "sensor_sim", "motor_bridge", "local_map", "behavior")


def children_of(pid: int) -> list[int]:
    """From /proc (every thread's children), so the test needs no procps on the machine. A process that
    exits while it is read (a compile step, a worker ending) has no children."""
    kids: list[int] = []
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return kids
    for task in tasks:
        try:
            kids += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids


def cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def started(pid: int) -> str:
    """The process's start time (clock ticks since boot): with the pid, who it is; pids are reused."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[19]
    except OSError:
        return ""


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not reaped by init yet) is not running
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def descendants(pid: int) -> list[int]:
    out = []
    for k in children_of(pid):
        out += [k, *descendants(k)]
    return out


#: A 60 m hall, the goal at its far end: at 0.05 m/s the run takes 20 simulated minutes, minutes of wall
#: time in lockstep on any machine, so the launcher is still running when the test stops it (the default
#: scenario ends after 90 simulated s, a few wall seconds on a fast machine).
HALL = """name: long_hall
world: {bounds: [0, 0, 61, 4]}
robot: {start: [0.5, 2.0, 0.0]}
goal: {pose: [60.5, 2.0, 0.0], tolerance: 0.3}
time_limit: 3600
"""


@pytest.mark.parametrize("how,jobs", [pytest.param(signal.SIGTERM, 1, id="sigterm"),
                                      pytest.param(signal.SIGKILL, 1, id="sigkill", marks=pytest.mark.slow),
                                      pytest.param(signal.SIGTERM, 2, id="sigterm-jobs2"),
                                      pytest.param(signal.SIGKILL, 2, id="sigkill-jobs2")])
def test_bench_killed_leaves_no_service_running(tmp_path, how, jobs):
    scenario = tmp_path / "long_hall.yaml"
    scenario.write_text(HALL)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "zenav.cli", "bench", str(scenario), "--no-pictures", "--out", str(out),
           "--set", "robot.max_linear=0.05"]
    if jobs > 1:                                              # two runs at once, each in a worker process
        cmd += ["--seeds", "2", "--jobs", str(jobs)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    n = jobs * (len(SERVICES) + 1) + (jobs if jobs > 1 else 0)     # + the worker processes
    who: dict[int, str] = {}
    logs = out / "logs"

    def up() -> bool:
        """Every process seen so far noted; true once each service has declared itself alive (wired and
        spinning: past imports and loading the numba kernels)."""
        if proc.poll() is not None:
            raise AssertionError(f"zenav bench ended (exit {proc.returncode}) before its services were up:\n"
                                 f"{proc.stderr.read()[-2000:]}")
        for k in descendants(proc.pid):
            if k not in who and "resource_tracker" not in cmdline(k):
                who[k] = started(k)
        alive_logs = sum("alive: wiring complete" in p.read_text(errors="replace") for p in logs.rglob("*.log"))
        return alive_logs == jobs * len(SERVICES)

    try:
        wait_until(up, 180, f"the services of {jobs} run(s) alive")
        kids = [k for k in descendants(proc.pid) if "resource_tracker" not in cmdline(k)]
        who.update({k: started(k) for k in kids if k not in who})
        assert len(kids) >= n, f"{len(kids)} processes under the launcher, expected its {n}: {kids}"
        proc.send_signal(how)
        proc.wait(10)
        left = lambda: [k for k in who if alive(k) and started(k) == who[k]]   # noqa: E731
        wait_until(lambda: not left(), 10.0, f"every service to exit ({left()} left)")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
        for k, t in who.items():
            if alive(k) and started(k) == t:        # still that process, not a new one with its pid
                os.kill(k, signal.SIGKILL)

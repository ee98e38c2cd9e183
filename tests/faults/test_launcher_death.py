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
    """From /proc (every thread's children), so the test needs no procps on the machine."""
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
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


@pytest.mark.parametrize("how,jobs", [(signal.SIGTERM, 1), (signal.SIGKILL, 1), (signal.SIGTERM, 2),
                                      (signal.SIGKILL, 2)], ids=["sigterm", "sigkill", "sigterm-jobs2", "sigkill-jobs2"])
def test_bench_killed_leaves_no_service_running(tmp_path, how, jobs):
    cmd = [sys.executable, "-m", "zenav.cli", "bench", "default", "--no-pictures", "--out", str(tmp_path),
           "--set", "robot.max_linear=0.05"]                  # a slow robot: the run outlasts the test
    if jobs > 1:                                              # two runs at once, each in a worker process
        cmd += ["--seeds", "2", "--jobs", str(jobs)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    n = jobs * (len(SERVICES) + 1) + (jobs if jobs > 1 else 0)     # + the worker processes
    who: dict[int, str] = {}
    try:
        kids = wait_until(lambda: (k := [p for p in descendants(proc.pid) if "resource_tracker" not in cmdline(p)])
                          and len(k) >= n and k, 90, f"the routers and services of {jobs} run(s)")
        who.update({k: started(k) for k in kids})
        logs = tmp_path / "logs"
        # Up means wired and spinning (past imports and the first compile of numba kernels, which on a
        # fresh clone takes longer than the exit bound below): each has declared itself alive.
        wait_until(lambda: sum("alive: wiring complete" in p.read_text(errors="replace") for p in logs.rglob("*.log"))
                   == jobs * len(SERVICES), 120, "the services alive")
        proc.send_signal(how)
        proc.wait(10)
        left = lambda: [k for k in kids if alive(k) and started(k) == who[k]]   # noqa: E731
        wait_until(lambda: not left(), 10.0, f"every service to exit ({left()} left)")
    finally:
        if proc.poll() is None:
            proc.kill()
        for k, t in who.items():
            if alive(k) and started(k) == t:        # still that process, not a new one with its pid
                os.kill(k, signal.SIGKILL)

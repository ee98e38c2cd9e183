"""motor_bridge core: velocity and acceleration limits, the command watchdog, the emergency stop.

Pure: the shell passes ``now``, a receive clock the sender of ``cmd_vel`` cannot move: its own monotonic
clock at the moment a message arrived, or, in lockstep simulation, the latest time the base reported
(``base/state``). A command's own ``stamp`` is never trusted with time:

- the watchdog trips when ``now`` is more than ``watchdog`` seconds past the last accepted command, so a
  command stamped in the far future cannot disable it, and it trips whether behavior died, froze or the
  network did;
- the stamp is only checked for sanity against the base's latest time (the stream clock of the sensor
  stamps commands carry): older than ``max_command_age`` is stale (a frozen behavior's backlog), ahead by
  more than ``max_future`` is impossible. Both are dropped and counted. No command is taken before the
  base has reported at all: motor_bridge starts stopped.

The e-stop is latched: ``engage`` holds it until ``release``; the shell decides who may release and keeps
the state on disk. Every output is finite and within the profile's limits, and last passes the collision
monitor (``collision_monitor.py``), which may only slow or stop it; a new scan re-checks the command the
base is executing.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from services.runtime.config import CollisionMonitorConfig, MotorBridgeConfig, RobotConfig

from .collision_monitor import CollisionMonitor

NOMINAL_STEP = 0.1   # s: the acceleration step for a first command or one after a silence (ours)


@dataclass(frozen=True)
class Output:
    linear: float
    angular: float
    reason: str          # "cmd", "limit", "watchdog", "estop", "start", plus collision-monitor actions


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


HELD_SCANS = 8       # lockstep: scans kept by seq for the command that answers them


class MotorBridgeCore:
    def __init__(self, robot: RobotConfig, cfg: MotorBridgeConfig, monitor: CollisionMonitorConfig | None = None,
                 *, estopped: bool = False, estop_reason: str = ""):
        self.robot = robot
        self.cfg = cfg
        self.monitor = CollisionMonitor(robot, monitor) if monitor is not None else None
        self.held_scans: dict[int, np.ndarray] = {}    # lockstep: the latest scans' near points by seq
        self.last_output = Output(0.0, 0.0, "start")
        self.last_cmd_at: float | None = None     # receive clock of the last accepted command
        self.base_time: float | None = None       # the base's latest reported time (stream clock)
        self.estopped = estopped
        self.estop_reason = estop_reason
        self.watchdog_tripped = False
        self.dropped: Counter[str] = Counter()    # commands not forwarded, by why
        self.watchdog_trips = 0

    # -- inputs ---------------------------------------------------------------------------------------------
    def base_report(self, stamp: float) -> None:
        """The base reported its time ``stamp`` (a restarted simulator may go back to 0)."""
        self.base_time = stamp

    def command(self, now: float, stamp: float, linear: float, angular: float, scan_seq: int = -1) -> Output | None:
        """A cmd_vel received at ``now`` (receive clock): the base command to send, or None if dropped.
        A command answering a scan held by :meth:`hold_scan` (``scan_seq``) is judged on that scan."""
        held = self.held_scans.get(scan_seq)
        if held is not None:
            self.monitor.scan(now, held)
        why = self._reject(stamp, linear, angular)
        if why:
            self.dropped[why] += 1
            return None
        if self.estopped:
            return self._emit(Output(0.0, 0.0, "estop"))
        r = self.robot
        v = _clip(linear, r.min_linear, r.max_linear)
        w = _clip(angular, -r.max_angular, r.max_angular)
        prev = self.last_output
        # Acceleration limits over the receive time since the previous command; the first command, or
        # one after a silence, starts from the last output with one nominal step.
        dt = NOMINAL_STEP if self.last_cmd_at is None else now - self.last_cmd_at
        if not 0.0 < dt <= self.cfg.watchdog:
            dt = NOMINAL_STEP
        v = _clip(v, prev.linear - r.max_linear_accel * dt, prev.linear + r.max_linear_accel * dt)
        w = _clip(w, prev.angular - r.max_angular_accel * dt, prev.angular + r.max_angular_accel * dt)
        self.last_cmd_at = now
        self.watchdog_tripped = False
        limited = abs(v - linear) > 1e-9 or abs(w - angular) > 1e-9
        return self._emit(self._monitored(now, Output(v, w, "limit" if limited else "cmd")))

    def scan(self, now: float, points: np.ndarray) -> Output | None:
        """A scan (points in the base frame) received at ``now``: a slower command if the one the base is
        executing is no longer safe, else None."""
        if self.monitor is None:
            return None
        self.monitor.scan(now, points)
        out = self.last_output
        if out.linear == 0.0 and out.angular == 0.0:
            return None
        checked = self._monitored(now, out)
        if checked is out:
            return None
        return self._emit(checked)

    def hold_scan(self, now: float, seq: int, points: np.ndarray) -> None:
        """Lockstep: the world stands still until scan ``seq`` is answered, and the command answering it
        is judged on it, whichever of the scan and an older command arrives first (runs stay
        deterministic). The newest scan also stands for a command that answers none held. Without a
        monitor nothing is judged, so nothing is held; the monitor's near points are held, not the scan."""
        if self.monitor is None:
            return
        self.monitor.scan(now, points)
        self.held_scans[seq] = self.monitor.points
        while len(self.held_scans) > HELD_SCANS:
            self.held_scans.pop(next(iter(self.held_scans)))

    def _monitored(self, now: float, out: Output) -> Output:
        if self.monitor is None:
            return out
        act = self.monitor.limit(now, out.linear, out.angular)
        if act.action in ("none", "disabled") or (act.linear == out.linear and act.angular == out.angular):
            return out
        return Output(act.linear, act.angular, act.action)

    def _reject(self, stamp: float, linear: float, angular: float) -> str:
        if not (math.isfinite(linear) and math.isfinite(angular) and math.isfinite(stamp)):
            return "nonfinite"
        if self.base_time is None:
            return "no_base"
        age = self.base_time - stamp
        if age > self.cfg.max_command_age:
            return "stale"
        if -age > self.cfg.max_future:
            return "future"
        return ""

    def tick(self, now: float) -> Output | None:
        """Watchdog check at receive time ``now``: a stop command if it trips now, else None."""
        if self.watchdog_tripped or self.last_cmd_at is None:
            return None
        # A clock that went backwards (a restarted simulator) also trips: the last command is not "recent".
        if now - self.last_cmd_at > self.cfg.watchdog or now < self.last_cmd_at - self.cfg.watchdog:
            self.watchdog_tripped = True
            self.watchdog_trips += 1
            return self._emit(Output(0.0, 0.0, "watchdog"))
        return None

    def engage(self, reason: str = "") -> Output:
        """Latch the e-stop (again, if already engaged: the stop is re-sent)."""
        self.estopped = True
        self.estop_reason = reason
        return self._emit(Output(0.0, 0.0, "estop"))

    def release(self) -> bool:
        """Unlatch the e-stop; True if it was engaged. The robot moves again only with a new command."""
        was = self.estopped
        self.estopped = False
        self.estop_reason = ""
        return was

    def _emit(self, out: Output) -> Output:
        self.last_output = out
        return out

"""motor_bridge core: velocity and acceleration limits, the command watchdog, the emergency stop.

Pure: time is the stamps of the messages it is given. The watchdog is judged on the base's own
stamps (``base/state``): when the base reports a time more than ``watchdog`` seconds after the last
command, the base is told to stop. So it trips whether the behavior died or the network did, and it is
deterministic in lockstep.
"""

from __future__ import annotations

from dataclasses import dataclass

from services.runtime.config import MotorBridgeConfig, RobotConfig


@dataclass(frozen=True)
class Output:
    linear: float
    angular: float
    reason: str          # "cmd", "limit", "watchdog", "estop"


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class MotorBridgeCore:
    def __init__(self, robot: RobotConfig, cfg: MotorBridgeConfig):
        self.robot = robot
        self.cfg = cfg
        self.last_output = Output(0.0, 0.0, "cmd")
        self.last_cmd_stamp: float | None = None
        self.estopped = False
        self.estop_reason = ""
        self.watchdog_tripped = False

    def command(self, stamp: float, linear: float, angular: float) -> Output:
        """A new cmd_vel at ``stamp``: the base command to send, after limits."""
        if self.estopped:
            self.last_cmd_stamp = stamp
            return self._emit(Output(0.0, 0.0, "estop"))
        r = self.robot
        v = _clip(linear, r.min_linear, r.max_linear)
        w = _clip(angular, -r.max_angular, r.max_angular)
        prev = self.last_output
        # Acceleration limits over the time since the previous command (by stamps); the first command,
        # or one after a long silence, starts from the last output with one nominal step of 0.1 s.
        dt = 0.1 if self.last_cmd_stamp is None else stamp - self.last_cmd_stamp
        if not 0.0 < dt <= self.cfg.watchdog:
            dt = 0.1
        v = _clip(v, prev.linear - r.max_linear_accel * dt, prev.linear + r.max_linear_accel * dt)
        w = _clip(w, prev.angular - r.max_angular_accel * dt, prev.angular + r.max_angular_accel * dt)
        self.last_cmd_stamp = stamp
        self.watchdog_tripped = False
        limited = abs(v - linear) > 1e-9 or abs(w - angular) > 1e-9
        return self._emit(Output(v, w, "limit" if limited else "cmd"))

    def base_time(self, stamp: float) -> Output | None:
        """The base reported time ``stamp``: a stop command if the watchdog trips now, else None."""
        if self.watchdog_tripped or self.last_cmd_stamp is None:
            return None
        if stamp - self.last_cmd_stamp > self.cfg.watchdog:
            self.watchdog_tripped = True
            return self._emit(Output(0.0, 0.0, "watchdog"))
        return None

    def set_estop(self, engaged: bool, reason: str = "") -> Output | None:
        changed = engaged != self.estopped
        self.estopped = engaged
        self.estop_reason = reason
        if engaged and changed:
            return self._emit(Output(0.0, 0.0, "estop"))
        return None

    def _emit(self, out: Output) -> Output:
        self.last_output = out
        return out

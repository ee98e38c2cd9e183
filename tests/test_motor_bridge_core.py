"""motor_bridge core: limits, acceleration, watchdog by base stamps, e-stop."""

import pytest

from services.motor_bridge.core import MotorBridgeCore
from services.runtime import load_config


@pytest.fixture
def core():
    cfg = load_config()
    return MotorBridgeCore(cfg.robot, cfg.motor_bridge)


def test_velocity_limits_clip(core):
    r = core.robot
    for k in range(50):  # long enough for the acceleration limit to let it reach the cap
        out = core.command(0.1 * k, 10.0, -10.0)
    assert out.linear == pytest.approx(r.max_linear) and out.angular == pytest.approx(-r.max_angular)
    assert out.reason == "limit"


def test_acceleration_limit_by_stamps(core):
    a = core.robot.max_linear_accel
    out = core.command(0.0, 0.5, 0.0)
    assert out.linear == pytest.approx(a * 0.1)
    out = core.command(0.05, 0.5, 0.0)  # 50 ms later: at most a * 0.05 more
    assert out.linear == pytest.approx(a * 0.15)
    for k in range(2, 20):
        out = core.command(0.05 * k, 0.5, 0.0)
    assert out.linear == pytest.approx(0.5) and out.reason == "cmd"


def test_watchdog_trips_once_after_silence(core):
    core.command(1.0, 0.2, 0.0)
    assert core.base_time(1.4) is None
    stop = core.base_time(1.51)
    assert stop is not None and stop.linear == 0.0 and stop.reason == "watchdog"
    assert core.base_time(1.6) is None  # already stopped: no repeat
    out = core.command(1.7, 0.2, 0.0)   # commands resume: so does motion
    assert out.linear > 0


def test_no_watchdog_before_first_command(core):
    assert core.base_time(100.0) is None


def test_estop_holds_zero_until_released(core):
    core.command(0.0, 0.1, 0.0)
    stop = core.set_estop(True, "button")
    assert stop is not None and stop.reason == "estop"
    assert core.command(0.1, 0.5, 0.5).linear == 0.0
    core.set_estop(False)
    assert core.command(0.2, 0.5, 0.0).linear > 0.0

"""The collision monitor: zones from the footprint, time to collision along the commanded arc."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navlib.footprint import ROLLOUT_STEP, collision_time, points_inside, swept
from navlib.beams import scan_points
from services.motor_bridge.collision_monitor import CollisionMonitor
from services.motor_bridge.core import MotorBridgeCore
from services.runtime import load_config

CFG = load_config()


def wall(x: float, half_width: float = 1.0, n: int = 81) -> np.ndarray:
    """Points of a wall across the robot's path, ``x`` metres ahead of the base origin."""
    return np.column_stack([np.full(n, x), np.linspace(-half_width, half_width, n)])


def monitor(**over) -> CollisionMonitor:
    return CollisionMonitor(CFG.robot, CFG.collision_monitor.model_copy(update=over))


def test_points_inside_a_square():
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    mask = points_inside(sq, np.array([[0, 0], [0.99, 0.5], [1.01, 0], [0, -1.2]]))
    assert mask.tolist() == [True, True, False, False]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), min_size=1, max_size=60),
       st.floats(-0.6, 0.6), st.one_of(st.just(0.0), st.floats(-1.5, 1.5)), st.integers(1, 3),
       st.floats(-1.2, 1.2), st.floats(-2.0, 2.0), st.floats(0.1, 25.0), st.floats(0.1, 25.0),
       st.one_of(st.just(math.inf), st.floats(0.0, 2.0)))
def test_the_footprint_kernels_answer_as_their_code_run_uncompiled(points, v, w, n, v0, w0, accel, alpha, reach):
    from navlib import footprint

    fp = np.asarray(CFG.robot.footprint_polygon(), float)
    pts = np.array(points, float).reshape(-1, 2)
    assert np.array_equal(footprint._points_inside(fp, pts), footprint._points_inside.py_func(fp, pts))
    args = (fp, pts, v0, w0, v, w, accel, alpha, 30, reach, 0.5, n)
    assert footprint._collision_time(*args) == footprint._collision_time.py_func(*args)


def _hits_at(fp, pts, v, w, t):
    """Scan points inside the footprint driven along the arc (v, w) for t seconds: the definition, one pose."""
    th = w * t
    x, y = ((v / w * math.sin(th), v / w * (1 - math.cos(th))) if abs(w) > 1e-9 else (v * t, 0.0))
    c, s = math.cos(th), math.sin(th)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return int(np.count_nonzero(points_inside(fp, np.column_stack([c * dx + s * dy, -s * dx + c * dy]))))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), max_size=60),
       st.floats(-0.6, 0.6), st.one_of(st.just(0.0), st.floats(-1.5, 1.5)), st.integers(1, 3))
def test_collision_time_is_the_first_rollout_pose_that_touches(points, v, w, n):
    """Checked pose by pose against the definition: the footprint at the returned time holds at least
    ``min_points`` points and no earlier pose of the rollout does; None means no pose within the horizon
    does (the one-pass version skips points beyond the footprint's circumscribed circle: this finds out
    if that ever drops a point that counts)."""
    fp = np.asarray(CFG.robot.footprint_polygon(), float)
    pts = np.array(points, float).reshape(-1, 2)
    horizon = CFG.collision_monitor.time_before_collision
    t_c = collision_time(fp, pts, v, w, horizon, n)
    times = [k * ROLLOUT_STEP for k in range(int(math.ceil(horizon / ROLLOUT_STEP)) + 1)]
    first = next((t for t in times if _hits_at(fp, pts, v, w, t) >= n), None)
    assert t_c == first


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), max_size=60),
       st.floats(-0.6, 0.6), st.one_of(st.just(0.0), st.floats(-1.5, 1.5)), st.floats(-1.0, 1.0),
       st.floats(-2.0, 2.0))
def test_a_base_that_gets_to_its_command_at_once_rolls_out_the_command_arc(points, v, w, v0, w0):
    """With unbounded accelerations the measured start does not matter: the rollout is the command's arc."""
    fp = np.asarray(CFG.robot.footprint_polygon(), float)
    pts = np.array(points, float).reshape(-1, 2)
    assert collision_time(fp, pts, v, w, 1.5, 1, start=(v0, w0)) == collision_time(fp, pts, v, w, 1.5, 1)


@pytest.mark.parametrize("gap, hit", [(0.55, True), (0.65, False)])
def test_a_braking_base_rolls_out_its_stopping_distance(gap, hit):
    """From 1 m/s, commanded to stop, braking at 0.8 m/s^2: it covers v^2 / 2a = 0.625 m, the distance the
    rollout reports, and touches a point 0.55 m ahead of its front edge, not one at 0.65 m."""
    from navlib.footprint import rollout

    fp = np.asarray(CFG.robot.footprint_polygon(), float)
    ahead = np.array([[fp[:, 0].max() + gap, 0.0]])
    t_c, clear = rollout(fp, ahead, 0.0, 0.0, 5.0, 1, start=(1.0, 0.0), accel=(0.8, 1.0))
    assert (t_c is not None) == hit
    if hit:
        assert gap - 0.05 <= clear <= gap            # the last clear pose: within one step of the point
    else:
        assert clear == pytest.approx(1.0 / (2 * 0.8), abs=1e-9)
        assert collision_time(fp, ahead, 0.0, 0.0, 5.0, 1) is None    # at once: it stops where it is
        assert collision_time(fp, ahead, 1.0, 0.0, 5.0, 1) is not None   # not braking: it gets there


def test_swept_zone_reaches_ahead_by_the_distance():
    fp = np.asarray(CFG.robot.footprint_polygon())
    zone = swept(fp, 0.3)
    front = fp[:, 0].max()
    assert zone[:, 0].max() == pytest.approx(front + 0.3)
    assert zone[:, 0].min() == pytest.approx(fp[:, 0].min())


def test_scan_points_drop_no_returns():
    pts = scan_points(-math.pi / 2 + math.pi / 2 * np.arange(3), np.array([1.0, np.nan, np.inf], np.float32), 0.02, 5.6)
    np.testing.assert_allclose(pts, [[0.0, -1.0]], atol=1e-6)


def test_scan_points_are_placed_by_the_lasers_mount():
    """A laser 0.3 m ahead of the base origin looking backwards sees a return at 0.2 m: 0.1 m ahead of the
    origin, not 0.2 m behind it (a mount taken as the origin would put obstacles in the wrong place)."""
    pts = scan_points(np.array([0.0]), np.array([0.2], np.float32), 0.02, 5.6, (0.3, 0.05, math.pi))
    np.testing.assert_allclose(pts, [[0.1, 0.05]], atol=1e-9)


def test_nothing_near_leaves_the_command_alone():
    m = monitor()
    m.scan(0.0, wall(3.0))
    act = m.limit(0.0, 0.5, 0.2)
    assert (act.linear, act.angular, act.action) == (0.5, 0.2, "none")


def test_stop_zone_stops_forward_motion_but_not_backing_away():
    m = monitor()
    edge = CFG.robot.radius
    m.scan(0.0, wall(edge + CFG.collision_monitor.stop_distance * 0.5))
    assert m.limit(0.0, 0.1, 0.0).linear == 0.0 and m.last.action == "stop"
    back = m.limit(0.0, -0.1, 0.0)
    assert back.linear == pytest.approx(-0.1) and back.action == "none"


def test_slowdown_zone_caps_the_speed():
    m = monitor()
    cfg = CFG.collision_monitor
    m.scan(0.0, wall(CFG.robot.radius + cfg.slowdown_distance * 0.9))
    act = m.limit(0.0, 0.5, 0.0)
    assert act.linear <= cfg.slowdown_speed + 1e-9 and act.action in ("slowdown", "approach")


def test_approach_keeps_time_before_collision():
    m = monitor()
    cfg = CFG.collision_monitor
    gap = 0.2                                   # m between the footprint and the wall
    m.scan(0.0, wall(CFG.robot.radius + 0.005 + gap))
    act = m.limit(0.0, 0.5, 0.0)                # 0.4 s from contact at 0.5 m/s: below 0.6 s
    assert act.action in ("approach", "slowdown")
    t_c = collision_time(m.footprint, m.points, act.linear, act.angular, cfg.time_before_collision, cfg.min_points)
    assert t_c is None or t_c >= cfg.time_before_collision - 0.06


def test_a_gently_braking_base_is_slowed_while_it_can_still_stop():
    """The Pioneer (0.3 m/s^2) at 0.6 m/s, 0.9 m from a wall: 1.5 s from contact, past Nav2's fixed 0.6 s
    horizon, but braking takes 2 s (0.6 m): the monitor scales the command to the braking horizon. The
    paper robot and the Jackal brake within the fixed horizon at every speed they reach."""
    cfg = load_config(overrides=["robot.profile=pioneer3dx"])
    m = CollisionMonitor(cfg.robot, cfg.collision_monitor)
    front = max(x for x, _ in cfg.robot.footprint_polygon())
    m.scan(0.0, wall(front + 0.9))
    act = m.limit(0.0, 0.6, 0.0)
    assert act.action == "approach" and act.linear == pytest.approx(0.6 * 1.5 / 2.0, abs=0.06)
    fixed = CollisionMonitor(cfg.robot.model_copy(update={"max_linear_accel": 1e9}), cfg.collision_monitor)
    fixed.scan(0.0, wall(front + 0.9))
    assert fixed.limit(0.0, 0.6, 0.0).action == "none"
    for profile in ("paper", "jackal"):
        c = load_config(overrides=[f"robot.profile={profile}"])
        mon = CollisionMonitor(c.robot, c.collision_monitor)
        assert mon.horizon(c.robot.max_linear) == c.collision_monitor.time_before_collision, profile


def test_turning_into_a_wall_beside_is_slowed():
    m = monitor()
    side = np.column_stack([np.linspace(-0.5, 1.5, 81), np.full(81, CFG.robot.radius + 0.1)])
    m.scan(0.0, side)
    straight = m.limit(0.0, 0.5, 0.0)
    assert straight.action == "none"
    turning = m.limit(0.0, 0.5, 1.5)            # an arc that curls left into the wall
    assert turning.action == "approach" and turning.linear < 0.5


def test_no_scan_or_a_stale_scan_is_a_stop():
    m = monitor()
    assert m.limit(0.0, 0.3, 0.0).action == "no_scan"
    m.scan(0.0, wall(3.0))
    assert m.limit(CFG.collision_monitor.scan_timeout + 0.01, 0.3, 0.0).linear == 0.0


def test_a_min_points_threshold_ignores_a_single_point():
    m = monitor(min_points=2)
    m.scan(0.0, np.array([[CFG.robot.radius + 0.01, 0.0]]))
    assert m.limit(0.0, 0.2, 0.0).action == "none"


def test_a_foreign_command_at_a_wall_never_reaches_contact():
    """Closed loop: 0.5 m/s straight at a wall, the core (limits + monitor) against a kinematic base."""
    core = MotorBridgeCore(CFG.robot, CFG.motor_bridge, CFG.collision_monitor)
    x, dt, wall_x = 0.0, 0.05, 1.5
    for k in range(200):
        t = k * dt
        core.base_report(t)
        core.scan(t, wall(wall_x - x))
        out = core.command(t, t, 0.5, 0.0)
        x += out.linear * dt
    gap = wall_x - x - CFG.robot.inscribed_radius
    assert 0.0 < gap <= CFG.collision_monitor.stop_distance + 0.05, gap


def test_lockstep_judges_a_command_on_the_scan_it_answers():
    """Lockstep holds scans by seq: a command answering a clear scan is not stopped by a later scan of
    a wall already received, and one answering the wall's scan is; the core keeps the last 8."""
    from services.motor_bridge.core import HELD_SCANS
    core = MotorBridgeCore(CFG.robot, CFG.motor_bridge, CFG.collision_monitor)
    core.base_report(0.0)
    core.hold_scan(0.0, 1, wall(5.0))
    core.hold_scan(0.0, 2, wall(CFG.robot.inscribed_radius + 0.01))     # the next: a wall in the stop zone
    assert core.command(0.1, 0.1, 0.3, 0.0, scan_seq=1).linear > 0.0
    assert core.command(0.2, 0.2, 0.3, 0.0, scan_seq=2).linear == 0.0
    for seq in range(3, 3 + HELD_SCANS):
        core.hold_scan(0.2, seq, wall(5.0))
    assert 1 not in core.held_scans and len(core.held_scans) == HELD_SCANS


def test_a_round_robot_touching_a_wall_may_turn_away_but_a_box_may_not_swing_into_it():
    """A circle turning on the spot sweeps no ground: with a wall 3 mm from it (inside the corners of the
    polygon the monitor rolls out) it may still turn, and not drive on. A rectangular footprint with the
    wall as close to its corner is stopped: its turn would swing the corner into the wall."""
    m = monitor()
    side = np.column_stack([np.linspace(-0.5, 0.5, 401), np.full(401, CFG.robot.radius + 0.003)])
    m.scan(0.0, side)
    assert m.limit(0.0, 0.0, 1.0).angular == 1.0
    assert m.limit(0.0, 0.3, 1.0).linear < 0.3
    box = load_config(overrides=["robot.profile=pioneer3dx"])
    mb = CollisionMonitor(box.robot, box.collision_monitor)
    y_side = max(y for _, y in box.robot.footprint_polygon())
    mb.scan(0.0, np.column_stack([np.linspace(-0.5, 0.5, 401), np.full(401, y_side + 0.003)]))
    assert mb.limit(0.0, 0.0, 1.0).angular < 1.0

"""The local grid map core (Tables 1-2): update by odometry, renew by scan, clearing, fading, window."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.local_map import LocalMapCore, kernels
from services.runtime import load_config

CFG = load_config()
PAPER = np.linspace(-math.pi / 2, math.pi / 2, 181)                  # the paper's 0..180 deg laser
URG = (np.arange(44, 726) - 384) * 2 * math.pi / 1024                 # URG-04LX, 240 deg, 682 beams
RMIN, RMAX = 0.02, 5.6


def core(**changes) -> LocalMapCore:
    return LocalMapCore(CFG.local_map.model_copy(update=changes), CFG.robot)


def scan_of_point(angles: np.ndarray, x: float, y: float, width: float = 0.0) -> np.ndarray:
    """Ranges that see only a small target at (x, y) in the laser frame (nothing else within range)."""
    r = np.full(len(angles), np.inf)
    b = math.atan2(y, x)
    half = max(width / 2 / math.hypot(x, y), 1e-9)
    hit = np.abs(angles - b) <= max(half, (angles[1] - angles[0]) / 2)
    r[hit] = math.hypot(x, y)
    return r


def near(points: np.ndarray, xy, tol: float = 0.06) -> int:
    return int((np.hypot(points[:, 0] - xy[0], points[:, 1] - xy[1]) <= tol).sum())


def test_valid_returns_become_points_in_the_base_frame():
    m = core()
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 2.0, 0.0), PAPER, RMIN, RMAX)
    pts = m.points()
    assert pts.dtype == np.float32 and pts.shape[1] == 2
    assert len(pts) >= 1 and near(pts, (2.0, 0.0)) == len(pts)
    assert m.ages().shape == (len(pts),) and np.all(m.ages() == 0.0)


def test_invalid_and_max_range_readings_are_not_obstacles():
    m = core()
    ranges = np.full(len(PAPER), 1.5)
    ranges[0:30] = np.nan
    ranges[30:60] = np.inf
    ranges[60:90] = RMAX          # max range = no return
    ranges[90:120] = 0.01         # below range_min
    ranges[120:150] = -np.inf
    m.process(0.0, (0.0, 0.0, 0.0), ranges, PAPER, RMIN, RMAX)
    bearings = np.degrees(np.arctan2(m.points()[:, 1], m.points()[:, 0]))
    r = np.hypot(m.points()[:, 0], m.points()[:, 1])
    assert len(r) >= 15                                               # 31 valid beams 2.6 cm apart, 5 cm cells
    assert np.all(bearings >= np.degrees(PAPER[150]) - 3.0)           # only the last 31 beams
    assert np.allclose(r, 1.5, atol=0.01)


def scan_of_world_point(angles, pose, xy, width=0.3):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = xy[0] - pose[0], xy[1] - pose[1]
    return scan_of_point(angles, c * dx + s * dy, -s * dx + c * dy, width)


def test_obstacle_out_of_view_is_remembered_after_a_90_degree_turn():
    """Fig. 1: an obstacle seen ahead ends up beside and behind the robot after it turns left 90 deg
    and drives on; out of the 180 deg laser's view, it must still be in the map where it really is."""
    m = core()
    obstacle = (1.0, 0.0)
    poses = [(0.0, 0.0, k * math.pi / 20) for k in range(11)] + [(0.0, 0.05 * k, math.pi / 2) for k in range(1, 11)]
    for k, pose in enumerate(poses):           # the laser sees the obstacle while it is in its view
        m.process(0.1 * k, pose, scan_of_world_point(PAPER, pose, obstacle), PAPER, RMIN, RMAX)
    pts = m.points()
    # world (1, 0) from (0, 0.5) facing +y is at base (-0.5, -1): behind on the right, bearing -117 deg
    assert near(pts, (-0.5, -1.0)) >= 1
    assert near(pts, (-0.5, -1.0), tol=0.2) == len(pts)
    assert m.ages().max() > 0.0


def test_update_step_moves_points_by_odometry_without_dragging_them():
    """Driving 1 m in 1 cm steps (less than a cell per cycle) moves the remembered point by exactly
    1 m: points are moved through the global frame, not re-rounded in the robot frame each cycle."""
    m = core()
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 2.0, 1.0), PAPER, RMIN, RMAX)
    start = m.points()[0].copy()
    no_return = np.full(len(PAPER), np.inf)
    for k in range(1, 101):
        # no returns with a 0.5 m max range: the beams prove nothing about the point 2 m away
        m.process(0.01 * k, (0.01 * k, 0.0, 0.0), no_return, PAPER, RMIN, 0.5)
    assert len(m.points()) == 1
    assert np.allclose(m.points()[0], start - (1.0, 0.0), atol=1e-4)


def test_points_seen_through_are_cleared_and_occluded_ones_kept():
    m = core()
    pose = (0.0, 0.0, 0.0)
    m.process(0.0, pose, scan_of_point(PAPER, 2.0, 0.5), PAPER, RMIN, RMAX)      # a person at (2, .5)
    m.process(0.1, pose, scan_of_point(PAPER, 2.0, -0.5), PAPER, RMIN, RMAX)     # ... walked, seen at -.5
    assert near(m.points(), (2.0, 0.5)) == 0                                     # seen through: gone
    assert near(m.points(), (2.0, -0.5)) >= 1
    # an obstacle appears in front of the remembered one: the remembered point is occluded, not cleared
    r = scan_of_point(PAPER, 1.0, -0.25, width=0.4)
    m.process(0.2, pose, r, PAPER, RMIN, RMAX)
    assert near(m.points(), (2.0, -0.5)) >= 1
    assert near(m.points(), (1.0, -0.25), tol=0.25) >= 1
    assert m.cleared_last == 0


def test_dropouts_do_not_clear_what_they_did_not_see():
    m = core()
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 2.0, 0.0), PAPER, RMIN, RMAX)
    m.process(0.1, (0.0, 0.0, 0.0), np.full(len(PAPER), np.nan), PAPER, RMIN, RMAX)
    assert near(m.points(), (2.0, 0.0)) >= 1
    m.process(0.2, (0.0, 0.0, 0.0), np.full(len(PAPER), np.inf), PAPER, RMIN, RMAX)
    assert len(m.points()) == 0                                                  # inf = no return: clear


def test_max_range_clearing_can_be_turned_off():
    m = core(clear_on_max_range=False)
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 2.0, 0.0), PAPER, RMIN, RMAX)
    m.process(0.1, (0.0, 0.0, 0.0), np.full(len(PAPER), RMAX), PAPER, RMIN, RMAX)
    assert near(m.points(), (2.0, 0.0)) >= 1


def test_unseen_memory_fades_by_stamps_and_seen_points_refresh():
    memory = CFG.local_map.memory
    m = core()
    m.process(10.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 1.5, 0.0), PAPER, RMIN, RMAX)
    turned = (0.0, 0.0, math.pi)                         # facing away: the point is behind, never seen
    m.process(10.0 + memory / 2, turned, np.full(len(PAPER), np.inf), PAPER, RMIN, RMAX)
    assert len(m.points()) == 1 and m.ages()[0] == pytest.approx(memory / 2)
    m.process(10.0 + memory + 0.05, turned, np.full(len(PAPER), np.inf), PAPER, RMIN, RMAX)
    assert len(m.points()) == 0
    # re-seen every cycle: never fades
    m2 = core()
    for k in range(int(3 * memory / 0.1)):
        m2.process(0.1 * k, (0.0, 0.0, 0.0), scan_of_point(PAPER, 1.5, 0.0), PAPER, RMIN, RMAX)
    assert len(m2.points()) >= 1 and m2.ages().max() == 0.0


def test_window_keeps_points_within_half_the_size():
    m = core()
    half = CFG.local_map.size / 2
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 3.5, 0.0), PAPER, RMIN, RMAX)
    assert near(m.points(), (3.5, 0.0)) >= 1
    m.process(0.1, (-1.0, 0.0, math.pi), np.full(len(PAPER), np.inf), PAPER, RMIN, 0.1)   # 4.5 m behind
    assert len(m.points()) == 0
    # one scan with a return inside the window and one outside it
    inside, outside = (half - 0.1, 0.5), (half + 0.5, -0.5)
    ranges = np.minimum(scan_of_point(PAPER, *inside), scan_of_point(PAPER, *outside))
    m.process(0.2, (0.0, 0.0, 0.0), ranges, PAPER, RMIN, RMAX)
    assert near(m.points(), inside) >= 1 and near(m.points(), outside, tol=0.3) == 0
    assert np.all(np.abs(m.points()) <= half)


def test_sensor_pose_is_applied():
    m = core()
    sensor = (0.2, 0.1, math.pi / 2)                   # laser 20 cm ahead, 10 cm left, looking left
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(PAPER, 1.0, 0.0), PAPER, RMIN, RMAX, sensor_pose=sensor)
    assert near(m.points(), (0.2, 1.1)) == len(m.points()) >= 1


def test_urg_scan_keeps_points_behind_its_240_degree_view():
    m = core()
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(URG, 1.0, 0.0), URG, RMIN, RMAX)
    m.process(0.1, (0.0, 0.0, math.pi), np.full(len(URG), np.inf), URG, RMIN, RMAX)
    assert near(m.points(), (-1.0, 0.0)) >= 1
    m.process(0.2, (0.0, 0.0, math.pi / 2), np.full(len(URG), np.inf), URG, RMIN, RMAX)   # now at -90: in view
    assert len(m.points()) == 0


def test_one_point_per_cell_and_stamps_going_back_reset():
    m = core()
    for k in range(5):
        m.process(0.1 * k, (0.0, 0.0, 0.0), scan_of_point(PAPER, 2.0, 0.0), PAPER, RMIN, RMAX)
    assert len(m.points()) == 1
    # stamps go back; the robot faces away, so the scan cannot clear the point and it is inside the window
    # and its memory: only the reset removes it
    m.process(0.0, (0.0, 0.0, math.pi), np.full(len(PAPER), np.inf), PAPER, RMIN, RMAX)
    assert len(m.points()) == 0 and m.stamp == 0.0


def test_bad_input_is_an_error():
    m = core()
    with pytest.raises(ValueError):
        m.process(0.0, (0.0, 0.0, 0.0), np.ones(3), np.ones(4), RMIN, RMAX)
    with pytest.raises(ValueError):
        m.process(float("nan"), (0.0, 0.0, 0.0), np.ones(3), np.ones(3), RMIN, RMAX)


FULL = np.arange(360) * 2 * math.pi / 360 - math.pi                   # a 360 deg laser, beams from -pi


def test_a_full_circle_laser_clears_across_the_seam_at_minus_pi():
    """A point seen by the last beam (179 deg) lies, once the robot turns 0.8 deg right, at 179.8 deg: past
    the last beam by more than half a spacing, nearest the first beam (-180 deg). The nearest-beam search
    must take bearings round the circle, or the point counts as out of view and is never cleared."""
    m = core()
    b = math.radians(179.0)
    m.process(0.0, (0.0, 0.0, 0.0), scan_of_point(FULL, 2.0 * math.cos(b), 2.0 * math.sin(b)), FULL, RMIN, RMAX)
    assert len(m.points()) == 1
    m.process(0.1, (0.0, 0.0, -math.radians(0.8)), np.full(len(FULL), np.inf), FULL, RMIN, RMAX)
    assert len(m.points()) == 0


def test_irregular_beams_clear_by_the_nearest_beam_only():
    """Beams not evenly spaced: a point is judged by the beam nearest its bearing, and one outside the
    field of view (beyond half the end spacing) is kept."""
    angles = np.array([-1.0, -0.5, -0.45, 0.0, 0.8])
    m = core()
    ranges = np.array([np.inf, np.inf, np.inf, 1.0, 1.0])
    m.process(0.0, (0.0, 0.0, 0.0), ranges, angles, RMIN, RMAX)
    assert len(m.points()) == 2
    # turned left by 0.7 rad: the first point (was at bearing 0) is now at -0.7, nearest beam -0.5; the second
    # (was 0.8) is at 0.1, nearest beam 0.0. Beam -0.5 sees free space, beam 0.0 returns short (0.5 m).
    m.process(0.1, (0.0, 0.0, 0.7), np.array([np.inf, np.inf, 0.5, 0.5, np.inf]), angles, RMIN, RMAX)
    assert near(m.points(), (math.cos(0.1), math.sin(0.1))) == 1          # occluded by beam 0.0: kept
    assert near(m.points(), (math.cos(-0.7), math.sin(-0.7))) == 0        # seen through by beam -0.5
    # turned right by 2 rad: the remembered point is at bearing 2.1, beyond 0.8 + 0.4: out of view, kept
    m.process(0.2, (0.0, 0.0, -1.3), np.full(5, np.inf), angles, RMIN, RMAX)
    assert near(m.points(), (math.cos(2.1), math.sin(2.1))) == 1


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(["paper", "urg", "full", "irregular", "one"]), st.integers(0, 2**32 - 1),
       st.booleans())
def test_the_compiled_cycle_is_its_uncompiled_self(laser, seed, clear_on_max):
    """The numba kernel against the same code run as Python, over a few cycles of random scans and moves."""
    rng = np.random.default_rng(seed)
    angles = {"paper": PAPER, "urg": URG, "full": FULL, "one": np.array([0.3]),
              "irregular": np.sort(rng.uniform(-2.0, 2.0, 40))}[laser]
    state = [(np.empty((0, 2)), np.empty(0, np.int64), np.empty(0)) for _ in range(2)]
    x = y = yaw = stamp = 0.0
    for _ in range(4):
        stamp += rng.uniform(0.0, 2.0)
        x, y, yaw = x + rng.normal(0, 0.1), y + rng.normal(0, 0.1), yaw + rng.normal(0, 0.3)
        ranges = rng.uniform(0.0, 6.5, len(angles))
        ranges[rng.uniform(size=len(angles)) < 0.1] = rng.choice([np.nan, np.inf, -np.inf, RMAX])
        out = []
        for k, fn in enumerate((kernels.cycle, kernels.cycle.py_func)):
            res = fn(*state[k], stamp, x, y, yaw, 0.1, 0.0, 0.05, ranges, angles, RMIN, RMAX, 3.0, 0.1,
                     clear_on_max, 0.05, 3.0)
            state[k] = res[:3]
            out.append(res)
        for a, b in zip(*out):
            assert np.array_equal(a, b)


def test_the_grid_carries_odometrys_speeds_at_the_scans_stamp():
    """What behavior's rolling checks start from: a scan between two odometry reports is matched with the
    pose and the speeds interpolated to its stamp, and the grid says them (through the wire too); a
    laser without odometry gives a grid without speeds, which behavior checks as before."""
    from schemas import LaserScan, LocalGrid
    from services.behavior.service import grid_velocity
    from services.local_map.service import MAX_PENDING_SCANS, NO_ODOMETRY, make_grid
    from services.runtime.sync import StampMatcher, interpolate_odom

    scan = LaserScan(stamp=1.05, seq=7, angle_min=-1.0, angle_increment=0.5, range_min=RMIN, range_max=RMAX,
                     ranges=np.array([1.0, 2.0, np.inf, 0.5, np.nan], np.float32))
    sync = StampMatcher(CFG.local_map.odom_wait, MAX_PENDING_SCANS, interpolate=interpolate_odom,
                        fallback=NO_ODOMETRY)
    assert sync.add_secondary(1.0, (0.0, 0.0, 0.0, 0.2, 0.0)) == []
    assert sync.add_primary(scan.stamp, scan) == []                 # waits for odometry at its stamp
    [(matched, state)] = sync.add_secondary(1.1, (0.04, 0.0, 0.02, 0.4, 0.2))
    grid = LocalGrid.decode(make_grid(core(), matched, state, CFG.local_map).encode())
    assert grid.origin.x == pytest.approx(0.02) and grid.origin.yaw == pytest.approx(0.01)
    assert grid_velocity(grid) == pytest.approx((0.3, 0.1))
    alone = make_grid(core(), scan, NO_ODOMETRY, CFG.local_map)
    assert alone.linear is None and grid_velocity(LocalGrid.decode(alone.encode())) is None

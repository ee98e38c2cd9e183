"""The localizer: its core on offline drives (the simulator's ray caster, odometry drifting by the motion
model), bad input, and the full stack through the router with pose from the localizer only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navlib.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from navlib.scenario import MovingObstacle, Scenario
from schemas import LocalizerState
from services.localizer import kernels
from services.localizer.core import (GLOBAL, LOST, TRACKING, LikelihoodField, Localizer, LocalizerError, kld_limit,
                                     low_variance_indices, odometry_increment, sample_motion_odometry)
from services.runtime.config import load_config
from zenav.locsim import REALISTIC_DRIFT, Scanner, drift_odometry, make_drive, pose_error, spin
from zenav.locsim import THREE_ROOMS as ROOMS
from zenav.testing import MRPB_DATA

CFG = load_config()
needs_mrpb = pytest.mark.skipif(not (MRPB_DATA / "room02").is_dir(), reason=f"MRPB data not at {MRPB_DATA}")


def mrpb(name: str) -> Scenario:
    from zenav.benchmarks import mrpb_scenarios

    return next(s for s in mrpb_scenarios(MRPB_DATA, include_dynamic=False) if s.name == name)


def run_drive(loc: Localizer, scanner: Scanner, truth: np.ndarray, odom: np.ndarray, people=None, t0: float = 0.0):
    """Feed a drive through the core; returns (errors K x 2, estimates)."""
    lp = scanner.laser
    errors, estimates = [], []
    for k, (tp, op) in enumerate(zip(truth, odom)):
        ranges = scanner.scan(tp, people(k, tp) if people else None)
        est = loc.update(t0 + 0.1 * k, tuple(op), ranges, scanner.angles, lp.range_min, lp.range_max)
        errors.append(pose_error(est.pose, tp))
        estimates.append(est)
    return np.asarray(errors), estimates


def offset(pose, dx, dy, dyaw):
    return (pose[0] + dx, pose[1] + dy, pose[2] + dyaw)


# --- the compiled kernel is the Python function --------------------------------------------------------------
def test_compiled_endpoint_lookup_equals_its_python_body():
    rng = np.random.default_rng(0)
    field = rng.random((40, 50)) * 2.0
    unknown = (rng.random((40, 50)) < 0.1).astype(np.uint8)
    particles = np.column_stack((rng.uniform(-1, 3, 30), rng.uniform(-1, 3, 30), rng.uniform(-3, 3, 30)))
    bx, by = rng.uniform(-2, 2, 25), rng.uniform(-2, 2, 25)
    fast, slow = np.empty((30, 25)), np.empty((30, 25))
    kernels.endpoint_distances(particles, bx, by, field, unknown, -0.2, 0.1, 0.05, 2.0, fast)
    kernels.endpoint_distances.py_func(particles, bx, by, field, unknown, -0.2, 0.1, 0.05, 2.0, slow)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
    assert (fast == 2.0).any() and (fast == -1.0).any() and ((fast >= 0) & (fast < 2.0)).any()


# --- pieces of the filter ------------------------------------------------------------------------------------
def test_compiled_scan_count_equals_its_python_body():
    rng = np.random.default_rng(1)
    open_ = rng.random((40, 50)) < 0.5
    occupied = (rng.random((40, 50)) < 0.02) & ~open_
    ex, ey = rng.uniform(-0.5, 3.0, 80), rng.uniform(-0.5, 2.5, 80)
    got = []
    for fn in (kernels.count_scan, kernels.count_scan.py_func):
        z = [np.zeros((40, 50), np.int32) for _ in range(4)]
        touched = np.zeros(80, np.int64)
        n = 0
        for scan_id in (1, 2):                     # the second scan repeats the first: every cell counts again
            n += fn(1.2, 0.9, ex, ey, 0.0, 0.0, 0.05, open_, occupied, scan_id, *z, touched[n:])
        got.append((n, touched[:n].copy(), *z))
    fast, slow = got
    assert fast[0] == slow[0] and all(np.array_equal(a, b) for a, b in zip(fast[1:], slow[1:]))
    hits, misses = fast[4], fast[5]
    assert hits.max() == misses.max() == 2 and np.all(hits[~open_] == 0) and np.all(misses[~open_] == 0)


def test_motion_model_spreads_with_distance_and_keeps_the_mean():
    rng = np.random.default_rng(1)
    start = np.zeros((20000, 3))
    inc = odometry_increment((0, 0, 0), (1.0, 0.0, 0.0))
    moved = sample_motion_odometry(start, inc, (0.0, 0.0, 0.04, 0.0), rng)
    assert abs(moved[:, 0].mean() - 1.0) < 0.01
    assert moved[:, 0].std() == pytest.approx(0.2, rel=0.05)          # sqrt(alpha3) x 1 m
    back = odometry_increment((0, 0, 0), (-0.5, 0.0, 0.0))             # reversing: rot1 = pi, no turn noise
    assert abs(back[0]) == pytest.approx(math.pi)
    rev = sample_motion_odometry(start[:100], back, (0.5, 0.0, 0.0, 0.0), rng)
    np.testing.assert_allclose(rev[:, 0], -0.5, atol=1e-9)


def test_low_variance_resampling_is_proportional():
    w = np.array([0.5, 0.25, 0.125, 0.125])
    idx = low_variance_indices(w, 800, np.random.default_rng(2))
    np.testing.assert_array_equal(np.bincount(idx, minlength=4), [400, 200, 100, 100])


def test_kld_bound_grows_with_the_bins():
    k = np.array([1, 2, 10, 100, 1000])
    n = kld_limit(k, 0.05, 0.99)
    assert n[0] == 0 and np.all(np.diff(n) > 0)
    # 100 bins at err 0.05, z 0.99: 99 / 0.1 x (1 - 2/891 + sqrt(2/891) x 0.99)^3 = 990 x 1.04466^3
    assert n[3] == pytest.approx(1128.65, abs=0.05)


# --- on MRPB maps ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def office():
    sc = mrpb("mrpb_office01add_1")
    scanner = Scanner(sc, CFG, seed=4)
    yield sc, scanner
    scanner.close()


@needs_mrpb
def test_converges_from_half_a_metre_and_20_degrees(office):
    sc, scanner = office
    drive = make_drive(sc, CFG, seed=4)
    loc = Localizer(sc.planner_grid(CFG.planner.resolution), CFG.localizer, seed=4)
    start = tuple(drive.truth[0])
    loc.set_pose(offset(start, 0.5 * math.cos(1.0), 0.5 * math.sin(1.0), math.radians(20)))
    before = pose_error(loc.s.estimate, start)
    assert before[0] > 0.3 and before[1] > math.radians(15)            # the cloud is centred off the truth
    err, est = run_drive(loc, scanner, drive.truth[:60], drive.odom[:60])
    # within 3 s of driving (30 scans) and from then on
    assert err[30:, 0].max() < 0.10, err[30:, 0].max()
    assert np.median(err[30:, 1]) < math.radians(1) and err[30:, 1].max() < math.radians(5)
    assert est[-1].status == TRACKING
    assert est[-1].particles < CFG.localizer.max_particles           # KLD shrank the set once converged


@needs_mrpb
def test_holds_its_error_bound_over_an_mrpb_drive_with_drifting_odometry():
    sc = mrpb("mrpb_room02_3")
    drive = make_drive(sc, CFG, drift=REALISTIC_DRIFT, seed=5)
    start = tuple(drive.truth[0])
    from navlib.geometry import compose

    odom_only = max(pose_error(compose(start, tuple(o)), tuple(t))[0] for o, t in zip(drive.odom, drive.truth))
    assert odom_only > 0.15        # the odometry alone leaves the bound: the scans must correct it
    scanner = Scanner(sc, CFG, seed=5)
    try:
        loc = Localizer(sc.planner_grid(CFG.planner.resolution), CFG.localizer, seed=5)
        loc.set_pose(start, 0.05, 0.02)
        err, est = run_drive(loc, scanner, drive.truth, drive.odom)
    finally:
        scanner.close()
    assert np.median(err[:, 0]) <= 0.05 and np.median(err[:, 1]) <= math.radians(1.0)
    assert np.percentile(err[:, 0], 99) <= 0.15
    assert all(e.status == TRACKING for e in est)


@needs_mrpb
def test_a_crowd_the_map_does_not_show_does_not_pull_it_off():
    sc = mrpb("mrpb_office02_1")
    # ten people walking against the robot along its path, 0.7 m to either side, at 1 m/s
    sc = sc.model_copy(update={"moving": [MovingObstacle(radius=0.25, waypoints=[(0, 0), (0.1, 0)])] * 10})
    drive = make_drive(sc, CFG, seed=6, max_steps=200)
    path = drive.truth
    side = np.where(np.arange(10) % 2 == 0, 0.7, -0.7)

    def people(k, pose):
        out = []
        for i in range(10):
            j = min(len(path) - 1, max(0, 12 * i + 30 - 2 * k))   # 2 path steps (~0.1 m) per scan
            x, y, a = path[j]
            out.append((x - side[i] * math.sin(a), y + side[i] * math.cos(a), 0.25))
        return np.asarray(out)

    scanner = Scanner(sc, CFG, seed=6)
    try:
        loc = Localizer(sc.planner_grid(CFG.planner.resolution), CFG.localizer, seed=6)
        loc.set_pose(tuple(drive.truth[0]), 0.05, 0.02)
        err, est = run_drive(loc, scanner, drive.truth, drive.odom, people=people)
    finally:
        scanner.close()
    assert sum(e.beams_skipped for e in est) > 0                    # the people's beams were left out
    assert all(e.status == TRACKING for e in est)                   # and people are no reason to be "lost"
    assert np.median(err[:, 0]) < 0.06 and err[:, 0].max() < 0.15, (np.median(err[:, 0]), err[:, 0].max())
    assert np.median(err[:, 1]) < math.radians(1) and err[:, 1].max() < math.radians(5)


# --- global localization --------------------------------------------------------------------------------------
@pytest.mark.parametrize("start", [(9.5, 2.8, 0.5), (1.8, 2.4, -2.0), (6.5, 3.5, 3.0)])
def test_global_localization_finds_the_robot_among_distinct_rooms(start):
    sc = Scenario.model_validate(ROOMS)
    truth = spin(start, 80)
    odom = drift_odometry(truth, REALISTIC_DRIFT, 7)
    scanner = Scanner(sc, CFG, seed=7)
    try:
        loc = Localizer(sc.planner_grid(CFG.localizer.map_resolution), CFG.localizer, seed=7)
        loc.set_global()
        assert loc.status == GLOBAL and len(loc.particles) == CFG.localizer.global_particles
        err, est = run_drive(loc, scanner, truth, odom)
    finally:
        scanner.close()
    found = [k for k, e in enumerate(est) if e.status == TRACKING]
    assert found, "global localization never converged"
    assert err[found[0], 0] < 0.25 and err[found[0], 1] < math.radians(10)     # found it ...
    assert err[-1, 0] < 0.08 and err[-1, 1] < math.radians(2)                 # ... and stays on it


def _near(particles: np.ndarray, pose, xy: float = 0.3, yaw: float = math.radians(10)) -> int:
    return int(((np.hypot(particles[:, 0] - pose[0], particles[:, 1] - pose[1]) < xy)
                & (np.abs((particles[:, 2] - pose[2] + math.pi) % (2 * math.pi) - math.pi) < yaw)).sum())


@needs_mrpb
def test_global_localization_draws_its_set_from_the_first_scan_and_finds_the_robot_on_a_large_map():
    """MRPB room02 (1415 m^2 free): 4000 particles spread blind put a handful near the robot; drawn by the
    correlative search from the first scan, hundreds, and the filter converges on the robot."""
    sc = mrpb("mrpb_room02_1")
    drive = make_drive(sc, CFG, seed=1)
    truth, odom = drive.truth[150:300], drive.odom[150:300]
    scanner = Scanner(sc, CFG, seed=1)
    try:
        loc = Localizer(sc.planner_grid(CFG.planner.resolution), CFG.localizer, seed=1)
        loc.set_global()
        blind = _near(loc.particles, truth[0])
        err, est = run_drive(loc, scanner, truth[:1], odom[:1])
        drawn = _near(loc.particles, truth[0])
        err, est = run_drive(loc, scanner, truth[1:], odom[1:], t0=0.1)
    finally:
        scanner.close()
    assert blind < 20 and drawn > 100, (blind, drawn)
    assert est[-1].status == TRACKING and err[-1, 0] < 0.1, (est[-1].status, err[-1])
    found = next(k for k, e in enumerate(est) if e.status == TRACKING)
    assert (err[found:, 0] < 0.2).all(), err[found:, 0].max()      # once converged, on the robot


def test_the_correlative_search_scores_the_true_pose_best():
    """In the three rooms (no two places alike), the single best (block, heading) of the search is the one
    holding the truth, and a set of 200 holds it too."""
    from services.localizer.core import correlative_search, select_beams

    sc = Scenario.model_validate(ROOMS)
    grid = sc.planner_grid(CFG.localizer.map_resolution)
    cfg = CFG.localizer
    loc = Localizer(grid, cfg, seed=3)
    scanner = Scanner(sc, CFG, seed=3)
    step = max(1, round(cfg.global_search_step / grid.resolution)) * grid.resolution
    heading_step = 2 * math.pi / cfg.global_search_headings
    try:
        for pose in [(9.5, 2.8, 0.5), (1.8, 2.4, -2.0), (6.5, 3.5, 3.0), (2.5, 1.2, 1.0)]:
            lp = scanner.laser
            beams = select_beams(scanner.scan(pose), scanner.angles, lp.range_min, lp.range_max, (0.0, 0.0, 0.0),
                                 cfg.max_beams)
            best = correlative_search(loc.field, beams, cfg, lp.range_max, 1, loc.rng)
            assert _near(best, pose, xy=step * math.sqrt(2), yaw=heading_step) == 1, (pose, best)
            drawn = correlative_search(loc.field, beams, cfg, lp.range_max, 200, loc.rng)
            assert len(drawn) == 200 and _near(drawn, pose, xy=step * math.sqrt(2), yaw=heading_step) > 0, pose
    finally:
        scanner.close()


def test_a_kidnapped_robot_is_reported_lost():
    sc = Scenario.model_validate(ROOMS)
    truth = np.vstack((spin((9.5, 2.8, 0.5), 30), spin((1.8, 2.4, 0.0), 50)))
    # the odometry does not see the robot carried from one room to the other
    odom = np.vstack((drift_odometry(truth[:31], (0, 0, 0, 0), 0), drift_odometry(truth[31:], (0, 0, 0, 0), 0)))
    from navlib.geometry import compose, relative

    odom[31:] = [compose(tuple(odom[30]), relative(tuple(truth[31]), tuple(t))) for t in truth[31:]]
    scanner = Scanner(sc, CFG, seed=8)
    try:
        loc = Localizer(sc.planner_grid(CFG.localizer.map_resolution), CFG.localizer, seed=8)
        loc.set_pose(tuple(truth[0]), 0.05, 0.02)
        _, est = run_drive(loc, scanner, truth, odom)
    finally:
        scanner.close()
    assert all(e.status == TRACKING for e in est[:31])
    lost_at = [k for k, e in enumerate(est) if e.status == LOST]
    assert lost_at and lost_at[0] - 31 <= (CFG.localizer.lost_time + 1.0) / 0.1


def test_lost_ends_only_after_the_estimate_has_been_good_for_lost_clear_time():
    """A cloud whose spread sits at ``lost_std_xy`` flapped lost / tracking every few scans (MRPB
    shopping_mall_partially_unknown_3: five times in 15 s). Lost begins at the first bad update and ends
    once the spread has been within bounds for ``lost_clear_time`` seconds without a break."""
    cfg = CFG.localizer
    loc = Localizer(small_room(), cfg)
    loc.set_pose((1.0, 1.0, 0.0))
    wide, tight = cfg.lost_std_xy * 1.2, cfg.lost_std_xy * 0.8
    # 10 Hz: good for 1 s, bad for 0.5 s, flapping (bad every other update) for 2 s, then good
    spreads = [tight] * 10 + [wide] * 5 + [wide, tight] * 10 + [tight] * 30
    states = []
    for k, std in enumerate(spreads):
        loc.s.covariance = np.diag([std * std, std * std, 0.01])
        loc.s.cluster_weight, loc.s.match = 1.0, 1.0
        loc._judge(0.1 * k)
        states.append(loc.status)
    last_bad = max(k for k, std in enumerate(spreads) if std == wide)
    clear = round(cfg.lost_clear_time / 0.1)
    assert clear >= 2 and states[:10] == [TRACKING] * 10
    assert states[10:last_bad + clear + 1] == [LOST] * (last_bad + clear - 9)       # no flap back in between
    assert states[last_bad + clear + 1:] == [TRACKING] * (len(spreads) - last_bad - clear - 1)


# --- the map's unknown cells, learned ------------------------------------------------------------------------
def grid_with_unknown(seed: int) -> OccupancyGrid:
    """A random map: scattered obstacles and strips of unknown cells."""
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(20, 90, 2))
    data = np.full((h, w), FREE, np.int8)
    data[rng.random((h, w)) < 0.03] = OCCUPIED
    for _ in range(4):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        data[r, c:c + int(rng.integers(3, 30))] = UNKNOWN
        data[r:r + int(rng.integers(3, 30)), c] = UNKNOWN
    return OccupancyGrid(data, 0.05, source="random")


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), max_dist=st.sampled_from([0.1, 0.5, 2.0]), batches=st.integers(1, 5))
def test_learned_obstacles_change_the_field_as_the_field_of_a_map_holding_them_would(seed, max_dist, batches):
    """The field is updated in a window around the learned cells: it must equal, everywhere, the field
    built from scratch on a map in which those cells are obstacles."""
    grid = grid_with_unknown(seed)
    field = LikelihoodField(grid, max_dist)
    rng = np.random.default_rng(seed)
    unknown = np.argwhere(grid.data == UNKNOWN)
    data = grid.data.copy()
    for _ in range(batches):
        pick = unknown[rng.choice(len(unknown), size=min(len(unknown), int(rng.integers(1, 8))), replace=False)]
        field._add_obstacles(pick[:, 0], pick[:, 1])
        data[pick[:, 0], pick[:, 1]] = OCCUPIED
    ref = LikelihoodField(OccupancyGrid(data, grid.resolution, grid.origin), max_dist)
    np.testing.assert_allclose(field.field, ref.field, atol=1e-12)
    assert np.array_equal(field.unknown, ref.unknown)


def unknown_wall() -> OccupancyGrid:
    """A 4 x 3 m room whose wall at x = 3.0 .. 3.1 m the map marks unknown."""
    data = np.full((60, 80), FREE, np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    data[5:55, 60:62] = UNKNOWN
    return OccupancyGrid(data, 0.05, source="room")


def wall_points(x: float, ys) -> np.ndarray:
    return np.column_stack([np.full(len(ys), x), ys])


def test_an_unknown_cell_becomes_an_obstacle_once_learn_hits_scans_ended_in_it():
    hits = CFG.localizer.learn_hits
    field = LikelihoodField(unknown_wall(), CFG.localizer.likelihood_max_dist)
    pose = (1.0, 1.5, 0.0)
    ys = np.linspace(-0.975, 0.975, 40)             # returns on the wall's face, x = 3.0 m in the map
    before = field.field.copy()
    for _ in range(hits - 1):
        assert field.learn(pose, wall_points(2.0, ys), (0.0, 0.0), hits) == 0
    assert np.array_equal(field.field, before) and field.learned == 0
    learned = field.learn(pose, wall_points(2.0, ys), (0.0, 0.0), hits)
    rows, cols = np.nonzero(field.occupied & (unknown_wall().data == UNKNOWN))
    assert learned == field.learned == len(rows) > 0
    assert set(cols) == {60}                        # the face's cells, not the wall's far column
    assert set(rows) == set(range(10, 50))          # y = 0.5 .. 2.5 m
    assert np.all(field.field[rows, cols] == 0.0)
    assert field.field[30, 50] == pytest.approx(0.475, abs=1e-9)    # 10 cells: 0.5 m centre to centre, 0.475 to the edge
    assert field.unknown[30, 60] == 0 and field.unknown[30, 61] == 1   # the far column stays unknown


def test_a_cell_the_beams_cross_as_often_as_they_end_in_is_not_learned():
    """A return from behind the unknown wall (say the wall has a door there) crosses its cells: they are
    seen free. Returns that end in them later, in as many scans as they were crossed, do not make them
    obstacles; one more does."""
    hits = CFG.localizer.learn_hits
    field = LikelihoodField(unknown_wall(), CFG.localizer.likelihood_max_dist)
    pose = (1.0, 1.525, 0.0)                        # row 30's centre line: the beam straight ahead stays in it
    for _ in range(hits):
        field.learn(pose, np.array([[2.8, 0.0]]), (0.0, 0.0), hits)   # through x = 3.0 .. 3.1, to x = 3.8
    assert field.misses[30, 60] == field.misses[30, 61] == hits and field.hits.sum() == 0
    for _ in range(hits):
        assert field.learn(pose, np.array([[2.0, 0.0]]), (0.0, 0.0), hits) == 0
    assert field.learn(pose, np.array([[2.0, 0.0]]), (0.0, 0.0), hits) == 1
    assert field.occupied[30, 60] and field.hits[30, 60] == hits + 1


def test_returns_behind_a_known_face_are_never_learned():
    """A map_server map marks unknown what lies behind a wall's face; returns that overshoot the face
    (a pose a little off, range noise) end there. Taken as obstacles they would read as perfect hits
    however far the pose is off towards the wall: a beam that crosses an obstacle counts nothing."""
    data = unknown_wall().data.copy()
    data[5:55, 60] = OCCUPIED                        # the face is known, the cells behind it unknown
    field = LikelihoodField(OccupancyGrid(data, 0.05, source="room"), CFG.localizer.likelihood_max_dist)
    pose = (1.0, 1.525, 0.0)
    for _ in range(5 * CFG.localizer.learn_hits):
        field.learn(pose, np.array([[2.06, 0.0], [2.06, 0.3]]), (0.0, 0.0), CFG.localizer.learn_hits)
    assert field.learned == 0 and field.hits.sum() == 0 and field.misses.sum() == 0
    assert field.unknown[30, 61] == 1                # still a cell that says nothing
    # the same cell seen from behind the wall is a face
    for _ in range(CFG.localizer.learn_hits):
        field.learn((3.5, 1.525, math.pi), np.array([[0.4, 0.0]]), (0.0, 0.0), CFG.localizer.learn_hits)
    assert field.learned == 1 and field.occupied[30, 61]


def unknown_beyond(sc: Scenario, x: float, resolution: float) -> OccupancyGrid:
    """The scenario's map with every obstacle from ``x`` on marked unknown (as MRPB's partially-unknown
    maps mark the obstacles they leave out); the world keeps them."""
    full = sc.planner_grid(resolution)
    data = full.data.copy()
    far = data[:, int((x - full.origin[0]) / full.resolution):]
    far[far == OCCUPIED] = UNKNOWN
    return OccupancyGrid(data, full.resolution, full.origin, source=sc.name)


def test_the_localizer_learns_only_while_tracking_on_a_tight_cloud():
    cfg = CFG.localizer
    sc = Scenario.model_validate({"name": "box", "world": {"bounds": [0, 0, 4, 3]},
                                  "robot": {"start": [1.0, 1.5, 0.0]}, "goal": {"pose": [2, 1.5, 0]},
                                  "laser": {"profile": "urg04lx", "noise": 0.01}})
    grid = unknown_beyond(sc, 3.8, 0.05)                     # the world's wall at x = 4 m, unknown to the map
    scanner = Scanner(sc, CFG, seed=3)
    try:
        ranges, lp = scanner.scan((1.0, 1.5, 0.0)), scanner.laser
        # the cloud after one update on this scan is a few cm and about a degree wide
        for update, learns in (({}, True), ({"learn_unknown": False}, False), ({"learn_std_xy": 0.002}, False),
                               ({"learn_std_yaw": 0.002}, False), ({"global_particles": 2000}, False)):
            loc = Localizer(grid, cfg.model_copy(update=update), seed=3)
            if "global_particles" in update:
                loc.set_global()
            else:
                loc.set_pose((1.0, 1.5, 0.0), 0.02, 0.01)
            est = loc.update(0.0, (0.0, 0.0, 0.0), ranges, scanner.angles, lp.range_min, lp.range_max)
            assert est.updated and (loc.field.hits.sum() > 0) == learns, (update, est.status)
    finally:
        scanner.close()


HALL = {"name": "hall", "world": {"bounds": [0, 0, 18, 3.5], "boxes": [
            {"at": [2.0 + 1.7 * i, 0.3 if i % 2 else 3.2], "size": [0.6, 0.6]} for i in range(9)]},
        "robot": {"start": [1.0, 1.75, 0.0]}, "goal": {"pose": [16.5, 1.75, 0.0]},
        "laser": {"profile": "urg04lx", "noise": 0.01}}


def test_a_hall_the_map_leaves_unknown_is_driven_on_what_the_localizer_learns_of_it():
    """Beyond x = 4 m the map marks every obstacle of an 18 m hall unknown (MRPB's partially-unknown maps
    do this to walls). Without learning, the few beams on the known walls behind pull the estimate metres
    off; learning what the laser keeps hitting, the localizer follows the hall with the error of odometry
    over the distance driven (no loop closes here)."""
    sc = Scenario.model_validate(HALL)
    grid = unknown_beyond(sc, 4.0, CFG.localizer.map_resolution)
    drive = make_drive(sc, CFG, drift=REALISTIC_DRIFT, seed=0)
    result = {}
    for learn in (False, True):
        scanner = Scanner(sc, CFG, seed=0)
        try:
            loc = Localizer(grid, CFG.localizer.model_copy(update={"learn_unknown": learn}), seed=0)
            loc.set_pose(tuple(drive.truth[0]), 0.05, 0.02)
            result[learn] = run_drive(loc, scanner, drive.truth, drive.odom)
        finally:
            scanner.close()
    off, on = result[False][0], result[True][0]
    assert np.percentile(off[:, 0], 99) > 1.0
    assert np.percentile(on[:, 0], 99) <= 0.35 and np.percentile(on[:, 1], 99) <= math.radians(3.0)
    assert result[True][1][-1].learned > 100 and result[False][1][-1].learned == 0


# --- bad input ------------------------------------------------------------------------------------------------
def small_room() -> OccupancyGrid:
    data = np.zeros((60, 80), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    data[20:30, 30:35] = OCCUPIED
    return OccupancyGrid(data, 0.05, (0.0, 0.0, 0.0), source="room")


def test_a_map_without_free_cells_is_a_clear_error():
    grid = OccupancyGrid(np.full((10, 10), OCCUPIED, np.int8), 0.1, source="solid.yaml")
    with pytest.raises(LocalizerError, match="solid.yaml: no free cell"):
        Localizer(grid, CFG.localizer)


def test_nan_scans_backward_time_and_odometry_jumps_warn_and_carry_on():
    loc = Localizer(small_room(), CFG.localizer, seed=9)
    loc.set_pose((1.0, 1.5, 0.0), 0.05, 0.05)
    angles = np.linspace(-2.0, 2.0, 100)
    nan_scan = np.full(100, np.nan)
    est = loc.update(1.0, (0.0, 0.0, 0.0), nan_scan, angles, 0.02, 5.6)
    assert est.status == TRACKING and not est.updated and "valid beams" in est.warning
    est = loc.update(1.1, (0.2, 0.0, 0.0), nan_scan, angles, 0.02, 5.6)     # motion kept for the next scan
    assert est.pose[0] == pytest.approx(1.2, abs=0.05) and all(map(math.isfinite, est.pose))
    est = loc.update(0.5, (0.2, 0.0, 0.0), nan_scan, angles, 0.02, 5.6)
    assert "time went backwards" in est.warning
    est = loc.update(0.6, (5.0, 0.0, 0.0), nan_scan, angles, 0.02, 5.6)
    assert "odometry jumped" in est.warning and est.pose[0] == pytest.approx(1.2, abs=0.1)
    est = loc.update(0.7, (float("nan"), 0.0, 0.0), nan_scan, angles, 0.02, 5.6)
    assert "not finite" in est.warning
    with pytest.raises(LocalizerError, match="ranges but"):
        loc.update(0.8, (5.0, 0.0, 0.0), np.ones(10), angles, 0.02, 5.6)
    with pytest.raises(LocalizerError, match="not finite"):
        loc.set_pose((float("nan"), 0.0, 0.0))


def test_no_pose_is_published_before_an_initial_pose():
    loc = Localizer(small_room(), CFG.localizer)
    est = loc.update(0.0, (0.0, 0.0, 0.0), np.ones(10), np.linspace(-1, 1, 10), 0.02, 5.6)
    assert est.status == LocalizerState.INITIALIZING.value and "initial pose" in est.warning


# --- through the router ---------------------------------------------------------------------------------------
@needs_mrpb
def test_the_full_stack_reaches_the_goal_with_the_localizer_and_no_truth_pose(tmp_path):
    from zenav.benchmarks import write_scenario
    from zenav.run import StackOptions, run_scenario
    from zenav.testing import free_port

    sc = write_scenario(mrpb("mrpb_office01add_1"), tmp_path)
    result = run_scenario(sc, StackOptions(port=free_port(), log_dir=tmp_path / "logs"))
    assert result.pose_source == "localizer"                            # the default with a map_server map
    assert result.success, result.reason
    assert result.collisions == 0
    assert result.localization["median"] < 0.08, result.localization
    assert result.localization["without_covariance"] == 0     # sensor_sim published no truth on `pose`
    log = (tmp_path / "logs" / "localizer.log").read_text()
    assert "state tracking" in log
    # the run keeps where the robot believed it was, for its picture: close to the true path throughout
    est, traj = np.asarray(result.estimate), np.asarray(result.trajectory)
    assert len(est) > 0.8 * result.time / 0.1
    gap = np.hypot(est[:, None, 1] - traj[None, :, 1], est[:, None, 2] - traj[None, :, 2]).min(axis=1)
    assert np.percentile(gap, 99) < 0.2


def no_return_scan(stamp: float):
    """A scan in which no beam returns: the filter does not update on it, the pose follows odometry."""
    from schemas import LaserScan

    return LaserScan(stamp=stamp, angle_min=-2.0, angle_increment=4.0 / 49, range_min=0.02, range_max=5.6,
                     ranges=np.full(50, np.nan, np.float32))


def test_the_service_takes_zenav_pose_and_publishes_pose_map_odom_and_status(router, probe, tmp_path):
    import subprocess
    import sys

    from navlib.mapio import save_map_yaml
    from schemas import LocalizerStatus, MapOdom, Odometry, Pose, Pose2D, keys
    from zenav.testing import ServiceProcess

    map_yaml = save_map_yaml(small_room(), tmp_path / "room.yaml")
    for key in (keys.POSE, keys.MAP_ODOM, keys.LOCALIZER_STATUS):
        probe.record(key)
    with ServiceProcess("localizer", router.endpoint, "--map", str(map_yaml), log_dir=tmp_path) as loc:
        probe.wait_alive("localizer", timeout=60)
        zenav = [sys.executable, "-m", "zenav.cli", "pose", "--connect", router.endpoint]
        out = subprocess.run([*zenav, "1.0", "1.5", "0.5", "--std-xy", "0.02", "--std-yaw", "0.02"],
                             capture_output=True, text=True, timeout=30)
        assert out.returncode == 0 and '"matched": true' in out.stdout, out.stdout + out.stderr
        stamp = [1.0]

        def send_scan(odom_x: float = 0.0):
            # odometry, then a scan with no returns: no filter update, the pose follows odometry
            probe.put(keys.ODOM, Odometry(stamp=stamp[0], pose=Pose(x=odom_x, y=0.0, yaw=0.0)))
            probe.put(keys.SCAN, no_return_scan(stamp[0]))
            stamp[0] += 0.1
            return probe.got(keys.POSE)

        from zenav.testing import wait_until

        first = wait_until(send_scan, 10, "a pose from the localizer", poll=0.2)[0]
        assert first.covariance is not None and first.frame == "map"
        assert first.pose.as_tuple() == pytest.approx((1.0, 1.5, 0.5), abs=0.02)   # where the robot is now
        at = stamp[0]
        send_scan(0.1)                      # 0.1 m forward by odometry: along the initial heading in the map
        moved = probe.wait_for(keys.POSE, lambda p: p.stamp == pytest.approx(at), timeout=10)
        assert moved.pose.x == pytest.approx(1.0 + 0.1 * math.cos(0.5), abs=0.02)
        assert moved.pose.y == pytest.approx(1.5 + 0.1 * math.sin(0.5), abs=0.02)
        assert isinstance(probe.wait_for(keys.MAP_ODOM), MapOdom)
        status: LocalizerStatus = probe.wait_for(keys.LOCALIZER_STATUS, lambda s: "valid beams" in s.message)
        assert status.state == LocalizerState.TRACKING
        out = subprocess.run([*zenav, "--global"], capture_output=True, text=True, timeout=30)
        assert out.returncode == 0
        wait_until(lambda: send_scan(0.1) and probe.got(keys.LOCALIZER_STATUS)[-1].state == LocalizerState.GLOBAL,
                   10, "global localization", poll=0.2)
        assert loc.alive, loc.log()


@pytest.mark.integration
def test_a_lost_localizer_is_reported_in_nav_status_and_holds_the_arrival(router, probe, tmp_path):
    from schemas import Goal, LocalGrid, LocalizerStatus, NavState, NavStatus, Pose, Pose2D, keys
    from zenav.testing import ServiceProcess

    probe.record(keys.NAV_STATUS, NavStatus)
    with ServiceProcess("behavior", router.endpoint, env={"ZENAV_STATE_DIR": str(tmp_path / "state")},
                        log_dir=tmp_path) as svc:
        probe.wait_alive("behavior", timeout=60)
        probe.put(keys.GOAL, Goal(stamp=1.0, id="g1", pose=Pose(x=3.0, y=0.0)))
        first = probe.wait_for(keys.NAV_STATUS, lambda s: s.goal_id == "g1", timeout=10)
        assert first.localization is None                       # no localizer heard from: nothing claimed
        probe.put(keys.LOCALIZER_STATUS, LocalizerStatus(stamp=1.1, state=LocalizerState.LOST,
                                                         std_xy=0.9, message="spread 0.90 m"))
        lost = probe.wait_for(keys.NAV_STATUS, lambda s: s.localization == LocalizerState.LOST, timeout=10)
        assert lost.message.startswith("localization lost (spread 0.90 m)") and lost.goal_id == "g1"

        def at_goal(stamp):                 # the pose at the goal and an empty local map at that stamp
            probe.put(keys.POSE, Pose2D(stamp=stamp, pose=Pose(x=3.0, y=0.0)))
            probe.put(keys.LOCAL_MAP, LocalGrid(stamp=stamp, seq=int(stamp * 10), origin=Pose(), resolution=0.05,
                                                size=6.0, points=np.empty((0, 2), np.float32), scan_seq=-1))

        at_goal(1.15)                       # lost: no arrival declared
        held = probe.wait_for(keys.NAV_STATUS, lambda s: "not confirmed" in s.message, timeout=10)
        assert held.state == NavState.WAITING and held.message.startswith("localization lost")
        probe.put(keys.LOCALIZER_STATUS, LocalizerStatus(stamp=1.2, state=LocalizerState.TRACKING))
        back = probe.wait_for(keys.NAV_STATUS, lambda s: s.localization == LocalizerState.TRACKING, timeout=10)
        assert "lost" not in back.message
        at_goal(1.25)
        probe.wait_for(keys.NAV_STATUS, lambda s: s.state == NavState.SUCCEEDED and s.goal_id == "g1", timeout=10)
        assert svc.alive, svc.log()

"""The related-method baselines' defining laws (no Zenoh, no clock): VFF's force sum, VFH+'s histograms and
valley choice, the elastic band's bubbles."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from schemas import Module, NavState
from services.behavior import eband, vfh, vff
from services.behavior.controller import CONTROLLERS
from navlib.geometry import to_frame
from services.runtime.config import load_config
from zenav import bench

CFG = load_config()
R = CFG.robot
CELL = CFG.local_map.resolution


def line(a, b, step=0.05) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(math.ceil(np.hypot(*(b - a)) / step)) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def simulate(core, obstacles_map: np.ndarray, start, steps: int, dt: float = 0.1):
    """Kinematic unicycle driven by the core's commands; yields (pose, decision) per cycle."""
    x, y, th = start
    for k in range(steps):
        pts = to_frame(obstacles_map, (x, y, th)) if len(obstacles_map) else np.empty((0, 2))
        d = core.step(k * dt, (x, y, th), pts, CELL)
        yield (x, y, th), d
        if d.nav_state != NavState.ACTIVE:
            return
        for _ in range(5):
            x += d.linear * math.cos(th) * dt / 5
            y += d.linear * math.sin(th) * dt / 5
            th += d.angular * dt / 5


def test_registry_bench_and_config_name_the_same_controllers():
    assert tuple(CONTROLLERS) == bench.CONTROLLERS == bench.CONTROLLER_GROUPS["all"]
    assert set(bench.CONTROLLER_GROUPS["both"]) == {"kang2008", "dwa"}


# --- VFF ---------------------------------------------------------------------------------------------------
P = CFG.vff


def forces(points, target=(2.0, 0.0)):
    return vff.force_sum(np.asarray(points, float).reshape(-1, 2), np.asarray(target, float), P.cell,
                         P.window_cells, P.c_max, P.f_cr, P.f_ct)


def test_vff_symmetric_obstacles_cancel_laterally():
    wall = line((-1.0, 0.6), (1.5, 0.6))
    f = forces(np.vstack((wall, wall * [1, -1])))
    assert abs(f.repulsive[1]) < 1e-9
    one = forces(wall)
    assert one.repulsive[1] < -0.1                      # one side alone pushes to the other side


def test_vff_single_obstacle_repels_along_the_line_with_inverse_square():
    p = np.array([[0.8, 0.6]])                           # 1 m away, one cell of certainty 1
    f = forces(p)
    direction = f.repulsive / np.hypot(*f.repulsive)
    np.testing.assert_allclose(direction, -np.array([0.8, 0.6]), atol=1e-9)
    np.testing.assert_allclose(np.hypot(*f.repulsive), P.f_cr * 1 / 1.0 ** 2, rtol=1e-9)
    far = forces(np.array([[1.6, 1.2]]))                 # twice as far: a quarter of the force
    np.testing.assert_allclose(np.hypot(*far.repulsive), np.hypot(*f.repulsive) / 4, rtol=1e-9)
    two = forces(np.array([[0.8, 0.6], [0.81, 0.61]]))  # two points in one cell: certainty 2
    np.testing.assert_allclose(np.hypot(*two.repulsive), 2 * np.hypot(*f.repulsive), rtol=0.05)


def test_vff_active_window_ignores_cells_outside_it():
    outside = (P.window_cells // 2 + 1) * P.cell
    assert forces(np.array([[outside, 0.0]])).cells == 0
    assert forces(np.array([[outside - P.cell, 0.0]])).cells == 1


def test_vff_attraction_points_to_the_target_with_constant_magnitude():
    for target in ((3.0, 1.0), (-0.5, -2.0)):
        f = forces(np.empty((0, 2)), target)
        np.testing.assert_allclose(f.attractive, P.f_ct * np.array(target) / np.hypot(*target), atol=1e-12)


def test_vff_steers_toward_the_resultant():
    core = vff.VFFCore(CFG)
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    wall_left = line((0.0, 0.45), (1.5, 0.45))
    d = core.step(0.0, (0.0, 0.0, 0.0), wall_left, CELL)
    r = core.last_forces.resultant
    assert d.module == Module.VFF and d.angular < 0                # pushed right, away from the wall
    assert d.angular == pytest.approx(max(-R.max_angular, P.k_s * math.atan2(r[1], r[0])))


# --- VFH+ --------------------------------------------------------------------------------------------------
V = CFG.vfh
N = V.sectors


def test_vfh_hysteresis_keeps_a_sector_between_the_thresholds():
    mid = (V.tau_low + V.tau_high) / 2
    h = np.array([V.tau_high + 1, mid, mid, V.tau_low - 0.5])
    was = np.array([False, True, False, True])
    np.testing.assert_array_equal(vfh.binary_histogram(h, was, V.tau_low, V.tau_high), [True, True, False, False])


def test_vfh_primary_histogram_enlarges_by_the_robot_radius():
    r_rs = R.radius + V.safety
    d = 1.0
    h = vfh.primary_histogram(np.array([[d, 0.0]]), N, V.window, V.a, r_rs)
    hit = np.flatnonzero(h > 0)
    gamma = math.asin(r_rs / d)
    spread = np.abs(vfh.sector_angle(hit, N))
    assert spread.max() <= gamma + 1e-9 and spread.max() > gamma - 2 * math.pi / N
    b = (V.a - 1) / V.window ** 2
    np.testing.assert_allclose(h[hit], V.a - b * d * d)
    # a sector says how near its nearest enlarged point is: a farther one behind it changes nothing
    both = vfh.primary_histogram(np.array([[d, 0.0], [1.5, 0.0], [1.6, 0.05]]), N, V.window, V.a, r_rs)
    assert both[0] == pytest.approx(V.a - b * d * d)


def test_vfh_mask_blocks_directions_the_turning_circle_cannot_reach():
    r_rs = R.radius + V.safety
    v = 0.5
    radius = v / R.max_angular                             # 0.33 m
    p = np.array([[0.0, radius + r_rs - 0.05]])            # beside the robot, on the left circle's reach
    phi_r, phi_l = vfh.turning_limits(p, v, R.max_angular, r_rs)
    assert phi_l == pytest.approx(math.pi / 2) and phi_r == -math.pi
    masked = vfh.masked_histogram(np.zeros(N, bool), phi_r, phi_l)
    ang = vfh.sector_angle(np.arange(N), N)
    assert masked[ang > math.pi / 2 + 1e-9].all() and not masked[(ang <= math.pi / 2) & (ang > -math.pi)].any()
    # standing still, the circles shrink to the robot: nothing is masked
    assert vfh.turning_limits(p, 0.0, R.max_angular, r_rs) == (-math.pi, math.pi)


def test_vfh_chooses_the_valley_nearest_the_target_by_the_cost_function():
    masked = np.ones(N, bool)
    left = [sector % N for sector in range(10, 15)]        # narrow valley centred on 12 (60 deg left)
    right = [sector % N for sector in range(-19, -14)]     # narrow valley centred on -17 (85 deg right)
    masked[left] = masked[right] = False
    cands = vfh.candidate_directions(masked, vfh.sector_of(math.radians(-60), N), V.s_max)
    assert set(cands) == {12, (-17) % N}
    # target 60 deg right: the right valley (25 deg from the target) wins despite the heading term
    k = vfh.choose(cands, vfh.sector_of(math.radians(-60), N), 0, 0, N, V.mu1, V.mu2, V.mu3)
    assert k == (-17) % N
    # with mu1 < mu2 + mu3 the heading and previous terms would pull it to the nearer left valley
    assert vfh.choose(cands, vfh.sector_of(math.radians(-60), N), 0, 0, N, 1.0, 2.0, 2.0) == 12


def test_vfh_wide_valley_offers_its_borders_and_the_target():
    masked = np.ones(N, bool)
    masked[[k % N for k in range(-20, 21)]] = False        # 41 sectors > s_max
    cands = set(vfh.candidate_directions(masked, 3, V.s_max))
    assert cands == {(-20 + V.s_max // 2) % N, 20 - V.s_max // 2, 3}
    cands = set(vfh.candidate_directions(masked, 15, V.s_max))      # the target beyond c_l: not offered
    assert cands == {(-20 + V.s_max // 2) % N, 20 - V.s_max // 2}


# --- elastic band ------------------------------------------------------------------------------------------
E = CFG.eband


def band_core():
    core = eband.EBandCore(CFG)
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.zeros(61), np.zeros(61))), "g")
    return core


def test_eband_bubbles_clear_the_obstacles_and_overlap():
    core = band_core()
    pole = np.array([[1.5 + 0.07 * math.cos(a), 0.05 + 0.07 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 12)])
    for k in range(5):
        d = core.step(0.1 * k, (0.0, 0.0, 0.0), pole, CELL)
    band = core.band.xy
    rho = eband.bubble_radius(cKDTree(pole), band, R.radius, E.rho_max)
    nearest = cKDTree(pole).query(band)[0]
    assert (rho <= nearest - R.radius + 1e-9).all()
    assert (rho[1:-1] > 0).all()                                   # the band left the pole
    gaps = np.hypot(*np.diff(band, axis=0).T)
    assert (gaps < rho[:-1] + rho[1:]).all()                       # consecutive bubbles overlap
    assert band[:, 1].min() < -R.radius                            # it went round below the pole
    assert d.path is not None and len(d.path) == len(band)


def test_eband_contracts_on_free_space():
    band = eband.Band(np.array([[0.0, 0.0], [0.5, 0.6], [1.0, 0.9], [1.5, 0.6], [2.0, 0.0]]))
    core = band_core()
    before = band.length
    for _ in range(10):
        core.relax(band, None)
    assert band.length < before - 0.3
    assert np.abs(band.xy[:, 1]).max() < 0.2
    np.testing.assert_allclose(band.xy[[0, -1]], [[0.0, 0.0], [2.0, 0.0]])        # the ends stay


def test_eband_maintenance_inserts_and_removes_bubbles():
    band = eband.Band(np.array([[0.0, 0.0], [2.0, 0.0]]))
    band.maintain(np.array([0.2, 0.2]), E.overlap, E.min_spacing, E.max_spacing)
    gaps = np.hypot(*np.diff(band.xy, axis=0).T)
    assert len(band.xy) > 2 and gaps.max() <= E.overlap * 0.4 + 1e-9
    crowded = eband.Band(np.column_stack((np.linspace(0, 1, 21), np.zeros(21))))
    crowded.maintain(np.full(21, 1.0), E.overlap, E.min_spacing, E.max_spacing)
    assert len(crowded.xy) < 21


# --- all three drive ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["vff", "vfh", "eband"])
def test_baseline_passes_a_pole_and_reaches_the_goal(name):
    core = CONTROLLERS[name](CFG)
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    pole = np.array([[2.5 + 0.08 * math.cos(a), 0.15 + 0.08 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 16)])
    least = math.inf
    last = None
    for (x, y, _), d in simulate(core, pole, (0.0, 0.0, 0.0), 400):
        least = min(least, float(np.hypot(pole[:, 0] - x, pole[:, 1] - y).min()) - R.radius)
        last = d
    assert last.nav_state == NavState.SUCCEEDED, last.reason
    assert least > 0.0


def test_eband_asks_the_planner_when_its_band_stays_in_collision():
    calls = []
    detour = np.array([[0.0, 0.0], [1.0, 2.0], [5.0, 2.0], [6.0, 0.0]])

    def replanner(pose, pts):
        calls.append(len(pts))
        return detour

    core = eband.EBandCore(CFG, replanner)
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.zeros(61), np.zeros(61))), "g")
    wall = line((1.0, -2.0), (1.0, 2.0))                        # across the plan and the band: no way round
    k = 0
    while not calls and k < 100:
        core.step(0.1 * k, (0.0, 0.0, 0.0), wall, CELL)
        k += 1
    assert calls and calls[0] > 0
    assert 0.1 * (k - 1) >= E.broken_time                        # only after the band stayed broken that long
    core.step(0.1 * k, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert core.band.xy[:, 1].max() > 1.0                         # the band now follows the detour

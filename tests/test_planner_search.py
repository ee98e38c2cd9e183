"""The planner's compiled kernels (A*, ALT landmarks, shortcuts), compiled and as plain Python, against
scikit-image's Dijkstra; the incremental cost grid against a full rebuild; and the new planner against the
old one (bench/planner_baseline.py) on every MRPB test."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt
from skimage.graph import MCP_Geometric

from navlib.mapio import load_map_yaml, load_mrpb_tests
from navlib.maps import OccupancyGrid
from services.planner import search
from services.planner.core import PlannerCore
from services.runtime import load_config
from zenav.testing import MRPB_DATA

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.planner_baseline import BaselinePlannerCore  # noqa: E402

CFG = load_config()
NO_LM, NO_GOAL = np.zeros((0, 0)), np.zeros(0)
needs_mrpb = pytest.mark.skipif(not MRPB_DATA.is_dir(), reason=f"MRPB data not at {MRPB_DATA} (set ZENAV_DATA)")


def random_costs(rng, shape=(24, 30), blocked=0.3) -> np.ndarray:
    costs = 1.0 + 2.0 * rng.random(shape)
    costs[rng.random(shape) < blocked] = np.inf
    return costs


def dijkstra(costs, s) -> np.ndarray:
    cum, _ = MCP_Geometric(costs, fully_connected=True).find_costs([s])
    return cum


def free_cells(costs, rng, k):
    rr, cc = np.nonzero(np.isfinite(costs))
    pick = rng.choice(len(rr), size=k, replace=False)
    return [(int(rr[i]), int(cc[i])) for i in pick]


def path_cost(costs, cells) -> float:
    step = np.hypot(*np.diff(cells, axis=0).T)
    return float((step * 0.5 * (costs[cells[:-1, 0], cells[:-1, 1]] + costs[cells[1:, 0], cells[1:, 1]])).sum())


@pytest.mark.parametrize("compiled", [True, False], ids=["numba", "python"])
def test_astar_finds_dijkstras_cost_on_random_grids_with_a_connected_collision_free_path(compiled):
    rng = np.random.default_rng(7)
    best_first = search.best_first if compiled else search.best_first.py_func
    for trial in range(8 if compiled else 2):
        costs = random_costs(rng)
        s, t = free_cells(costs, rng, 2)
        lm = search.landmarks(costs, s[0] * costs.shape[1] + s[1], 3) if trial % 2 else NO_LM
        flat_t = t[0] * costs.shape[1] + t[1]
        g, parent = best_first(costs, s[0] * costs.shape[1] + s[1], flat_t, 1.0, lm,
                               lm[flat_t] if lm.shape[1] else NO_GOAL)
        expected = dijkstra(costs, s)[t]
        if not np.isfinite(expected):
            assert not np.isfinite(g[flat_t])
            continue
        assert g[flat_t] == pytest.approx(expected, rel=1e-12)
        astar = search.astar if compiled else search.astar.py_func
        cells, cost = astar(costs, s[0], s[1], t[0], t[1], 1.0, lm, lm[flat_t] if lm.shape[1] else NO_GOAL)
        assert tuple(cells[0]) == s and tuple(cells[-1]) == t
        assert np.abs(np.diff(cells, axis=0)).max() == 1            # 8-connected steps
        assert np.isfinite(costs[cells[:, 0], cells[:, 1]]).all()   # never through a blocked cell
        assert path_cost(costs, cells) == pytest.approx(cost, rel=1e-12)
        assert cost == pytest.approx(expected, rel=1e-12)


def test_python_and_numba_searches_agree_cell_for_cell():
    rng = np.random.default_rng(3)
    costs = random_costs(rng, (16, 16), 0.2)
    s, t = free_cells(costs, rng, 2)
    a = search.astar(costs, s[0], s[1], t[0], t[1], 1.0, NO_LM, NO_GOAL)
    b = search.astar.py_func(costs, s[0], s[1], t[0], t[1], 1.0, NO_LM, NO_GOAL)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]


def test_landmark_heuristic_is_admissible_even_after_walls_are_added():
    """|d(L, goal) - d(L, v)| from the static map never exceeds the true cost on a map with more walls."""
    rng = np.random.default_rng(11)
    for _ in range(4):
        costs = random_costs(rng, (20, 20), 0.2)
        (first,) = free_cells(costs, rng, 1)
        lm = search.landmarks(costs, first[0] * 20 + first[1], 4)
        walled = costs.copy()
        walled[rng.random(costs.shape) < 0.1] = np.inf
        (t,) = free_cells(walled, rng, 1)
        truth = dijkstra(walled, t).ravel()        # cost from every cell to t (steps cost the same both ways)
        flat_t = t[0] * 20 + t[1]
        for v in np.nonzero(np.isfinite(truth))[0]:
            h = search._heuristic(v, 20, flat_t, t[0], t[1], 1.0, lm, lm[flat_t])
            assert h <= truth[v] + 1e-9


def test_no_connection_gives_an_empty_path_and_infinite_cost():
    costs = np.ones((5, 9))
    costs[:, 4] = np.inf
    cells, cost = search.astar(costs, 2, 0, 2, 8, 1.0, NO_LM, NO_GOAL)
    assert len(cells) == 0 and cost == np.inf


def test_line_cells_match_scikit_image_bresenham():
    from skimage.draw import line
    rng = np.random.default_rng(5)
    for _ in range(200):
        r0, c0, r1, c1 = (int(x) for x in rng.integers(0, 40, 4))
        rr, cc = line(r0, c0, r1, c1)
        ours = search.line_cells(r0, c0, r1, c1)
        assert set(map(tuple, ours)) == set(zip(rr.tolist(), cc.tolist()))


def test_incremental_cost_grid_equals_a_full_rebuild_as_walls_come_and_go():
    rng = np.random.default_rng(2)
    data = np.zeros((80, 90), np.int8)
    data[rng.random(data.shape) < 0.02] = 100
    core = PlannerCore(OccupancyGrid(data, 0.1), CFG.planner, CFG.robot)
    core.register_obstacles(rng.uniform(0.5, 3.0, (30, 2)), now=0.0)
    core.register_obstacles(rng.uniform(4.0, 8.0, (30, 2)), now=5.0)
    angles = np.linspace(-np.pi, np.pi, 60, endpoint=False)
    marked, _ = core.learn_scan((4.5, 4.0, 0.3), rng.uniform(1.0, 3.5, 60), angles, 0.05, 4.0, now=6.0)
    assert marked > 20
    for now in (6.0, 21.0, 26.0, 70.0):        # all, first batch expired, second too, learned too
        cg = core._cost_grid(now)
        full = core._build(core.static_lethal | core._active(now), None)
        for name in ("lethal", "blocked", "costs", "clearance"):
            np.testing.assert_allclose(getattr(cg, name), getattr(full, name), err_msg=f"{name} at {now}")


@needs_mrpb
def test_new_plans_are_collision_free_and_at_most_1_percent_longer_than_the_old_ones_on_every_mrpb_test():
    checked = 0
    for yaml_path in sorted(MRPB_DATA.glob("*/map.yaml")):
        grid = load_map_yaml(yaml_path)
        new = PlannerCore(grid, CFG.planner, CFG.robot)
        old = BaselinePlannerCore(grid, CFG.planner, CFG.robot)
        blocked = new.blocked(0.0)
        for (sx, sy, _), (gx, gy, _) in load_mrpb_tests(yaml_path.parent):
            a, b = old.plan((sx, sy), (gx, gy), 0.0), new.plan((sx, sy), (gx, gy), 0.0)
            assert a.ok and b.ok, (yaml_path.parent.name, b.message)
            xy = b.poses[:, :2]
            pts = np.vstack([np.linspace(p, q, max(2, int(np.hypot(*(q - p)) / 0.02)))
                             for p, q in zip(xy[:-1], xy[1:])])
            cells = grid.world_to_cell(pts)
            assert not blocked[cells[:, 0], cells[:, 1]].any(), yaml_path.parent.name
            assert b.length <= 1.01 * a.length, (yaml_path.parent.name, a.length, b.length)
            checked += 1
    assert checked >= 20


@pytest.mark.parametrize("compiled", [True, False])
def test_simplify_keeps_the_ends_and_leaves_out_only_vertices_within_the_tolerance(compiled):
    fn = search.simplify if compiled else search.simplify.py_func
    rng = np.random.default_rng(5)
    for _ in range(40):
        xy = np.cumsum(rng.normal(0.0, 0.1, (int(rng.integers(2, 60)), 2)), axis=0)
        tol = float(rng.uniform(0.005, 0.1))
        kept = fn(xy, tol)
        assert kept[0] == 0 and kept[-1] == len(xy) - 1 and np.all(np.diff(kept) > 0)
        out = xy[kept]
        a, d = out[:-1], np.diff(out, axis=0)
        for p in xy:
            t = np.clip(((p - a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
            assert np.hypot(*(a + t[:, None] * d - p).T).min() <= tol + 1e-12
    line = np.column_stack((np.linspace(0, 1, 11), np.zeros(11)))
    assert list(fn(line, 1e-6)) == [0, 10]           # a straight run is its two ends


def test_centre_path_compiled_and_uncompiled_agree_and_never_lose_clearance():
    rng = np.random.default_rng(8)
    for _ in range(20):
        lethal = rng.random((20, 24)) < 0.15
        xy = rng.uniform(0.3, 1.9, (int(rng.integers(2, 6)), 2))
        clearance = distance_transform_edt(~lethal) * 0.1 - 0.05
        args = (np.ascontiguousarray(xy), lethal, clearance, 0.0, 0.0, 0.1, 0.35, 0.1, 10)
        a, b = search.centre_path(*args), search.centre_path.py_func(*args)
        np.testing.assert_allclose(a, b, atol=1e-12)
        assert np.allclose(a[0], xy[0]) and np.allclose(a[-1], xy[-1])
        plain = search.centre_path(np.ascontiguousarray(xy), lethal, clearance, 0.0, 0.0, 0.1, 0.35, 0.0, 10)
        assert plain.shape == a.shape                    # the same samples, none moved
        for p, q in zip(a, plain):
            assert math.hypot(*(p - q)) <= 0.1 + 1e-12   # at most one cell
            here = search._box_clearance(q[0], q[1], lethal, 0.0, 0.0, 0.1, 6, 0.35)
            assert search._box_clearance(p[0], p[1], lethal, 0.0, 0.0, 0.1, 6, 0.35) >= here - 1e-12

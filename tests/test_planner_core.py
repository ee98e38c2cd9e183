"""PlannerCore on real MRPB maps and on small worlds built to make one behaviour show."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zenav.testing import MRPB_DATA
from scipy.ndimage import distance_transform_edt

from services.planner.core import PlannerCore
from services.runtime import load_config
from navlib.mapio import load_map_yaml, load_mrpb_tests
from navlib.distance import distance_to_boxes
from navlib.maps import OCCUPIED, UNKNOWN, OccupancyGrid
from navlib.scenario import Scenario

MRPB = MRPB_DATA
needs_mrpb = pytest.mark.skipif(not MRPB.is_dir(), reason=f"MRPB data not at {MRPB} (set ZENAV_DATA)")
CFG = load_config()
RADIUS = CFG.robot.radius
MEMORY = CFG.planner.replan_memory


def two_routes(resolution: float = 0.1) -> OccupancyGrid:
    """A 12 x 6 m room with a 6 x 3.5 m block in the middle: a 1.5 m corridor below it (the short way
    from (1, 0.75) to (11, 0.75)) and a 1 m corridor above it (the long way round)."""
    scen = Scenario.model_validate({
        "name": "two_routes",
        "world": {"bounds": [0, 0, 12, 6], "boxes": [{"at": [6.0, 3.25], "size": [6.0, 3.5]}]},
        "robot": {"start": [1.0, 0.75, 0.0]}, "goal": {"pose": [11.0, 0.75, 0.0]}})
    return scen.planner_grid(resolution)


def wall(x: float, y0: float, y1: float, step: float = 0.05) -> np.ndarray:
    ys = np.arange(y0, y1 + 1e-9, step)
    return np.column_stack([np.full_like(ys, x), ys])


START, GOAL = (1.0, 0.75), (11.0, 0.75)
LOWER_WALL = wall(6.0, 0.0, 1.5)      # across the short corridor
UPPER_WALL = wall(6.0, 5.0, 6.0)      # across the long way round


def core_for(grid: OccupancyGrid, **planner) -> PlannerCore:
    return PlannerCore(grid, CFG.planner.model_copy(update=planner), CFG.robot)


def min_clearance_along(grid: OccupancyGrid, poses: np.ndarray, lethal: np.ndarray | None = None,
                        step: float = 0.02) -> float:
    """Smallest distance from the path (sampled every ``step``) to an obstacle cell's edge, computed
    here from the grid alone (not from the planner's own arrays)."""
    if lethal is None:
        lethal = grid.data == OCCUPIED
    clearance = distance_transform_edt(~lethal) * grid.resolution - grid.resolution / 2
    xy = poses[:, :2]
    samples = [xy[0:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(2, int(math.ceil(np.hypot(*(b - a)) / step)) + 1)
        samples.append(np.linspace(a, b, n))
    cells = grid.world_to_cell(np.vstack(samples))
    assert grid.inside(cells).all(), "path leaves the map"
    return float(clearance[cells[:, 0], cells[:, 1]].min())


def crosses(poses: np.ndarray, x: float, y0: float, y1: float) -> bool:
    """Whether the polyline crosses the vertical line x between y0 and y1."""
    xy = poses[:, :2]
    for a, b in zip(xy[:-1], xy[1:]):
        if (a[0] - x) * (b[0] - x) <= 0 and a[0] != b[0]:
            y = a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])
            if y0 <= y <= y1:
                return True
    return False


# --- MRPB ------------------------------------------------------------------------------------------------
@needs_mrpb
def test_maze_known_start_goal_gives_a_collision_free_path():
    grid = load_map_yaml(MRPB / "maze" / "map.yaml")
    (sx, sy, _), (gx, gy, gyaw) = load_mrpb_tests(MRPB / "maze")[0]
    result = core_for(grid).plan((sx, sy), (gx, gy), now=0.0, goal_yaw=gyaw)
    assert result.ok, result.message
    poses = result.poses
    assert poses.dtype == np.float64 and poses.shape[1] == 3
    np.testing.assert_allclose(poses[0, :2], (sx, sy))
    np.testing.assert_allclose(poses[-1, :2], (gx, gy))
    assert poses[-1, 2] == pytest.approx(math.atan2(math.sin(gyaw), math.cos(gyaw)))
    # The body of the robot never touches a wall, anywhere along the smoothed path.
    assert min_clearance_along(grid, poses) >= RADIUS
    # Each pose faces the next one.
    d = np.diff(poses[:, :2], axis=0)
    np.testing.assert_allclose(np.cos(poses[:-1, 2] - np.arctan2(d[:, 1], d[:, 0])), 1.0, atol=1e-9)
    # The maze forces a long detour (straight-line distance is ~23 m), and smoothing removed the stairs.
    assert result.length > 1.5 * math.hypot(gx - sx, gy - sy)
    assert len(poses) < result.search_cells / 3


@pytest.mark.parametrize("folder", sorted(p.parent.name for p in MRPB.glob("*/map.yaml")))
def test_every_mrpb_test_plans_collision_free(folder):
    grid = load_map_yaml(MRPB / folder / "map.yaml")
    core = core_for(grid)
    for (sx, sy, _), (gx, gy, _) in load_mrpb_tests(MRPB / folder):
        result = core.plan((sx, sy), (gx, gy), now=0.0)
        assert result.ok, f"{folder}: {result.message}"
        assert min_clearance_along(grid, result.poses) >= RADIUS


# --- replanning ------------------------------------------------------------------------------------------
def test_a_wall_registered_across_the_corridor_makes_the_planner_go_the_other_way():
    grid = two_routes()
    core = core_for(grid)
    direct = core.plan(START, GOAL, now=10.0)
    assert direct.ok and direct.length < 10.5
    assert not crosses(direct.poses, 6.0, 4.9, 6.0)

    assert core.register_obstacles(LOWER_WALL, now=10.0) > 0
    detour = core.plan(START, GOAL, now=10.5)
    assert detour.ok, detour.message
    assert crosses(detour.poses, 6.0, 5.0, 6.0), "the detour takes the upper corridor"
    assert not crosses(detour.poses, 6.0, 0.0, 1.5)
    assert detour.length > direct.length + 5.0
    # It keeps the robot clear of the registered wall as well as of the map's walls.
    lethal = grid.data == OCCUPIED
    lethal[tuple(grid.world_to_cell(LOWER_WALL).T)] = True
    assert min_clearance_along(grid, detour.poses, lethal) >= RADIUS


def test_a_full_block_gives_no_path_and_registered_walls_expire():
    core = core_for(two_routes())
    core.register_obstacles(LOWER_WALL, now=10.0)
    core.register_obstacles(UPPER_WALL, now=12.0)
    blocked = core.plan(START, GOAL, now=12.0)
    assert blocked.status == "no_path" and len(blocked.poses) == 0
    assert "no path" in blocked.message

    # The lower wall goes first (registered earlier): the long way round is still shut, the short one opens.
    reopened = core.plan(START, GOAL, now=10.0 + MEMORY + 0.1)
    assert reopened.ok and reopened.length < 10.5
    assert core.replan_cells(10.0 + MEMORY + 0.1) > 0          # the upper wall is still remembered
    assert core.replan_cells(12.0 + MEMORY + 0.1) == 0


def test_re_registering_refreshes_memory():
    core = core_for(two_routes())
    core.register_obstacles(LOWER_WALL, now=0.0)
    core.register_obstacles(LOWER_WALL, now=MEMORY - 1.0)       # the people are still there
    assert not crosses(core.plan(START, GOAL, now=MEMORY + 0.5).poses, 6.0, 0.0, 1.5)
    assert core.plan(START, GOAL, now=2 * MEMORY).length < 10.5


def test_replan_memory_is_configurable():
    core = core_for(two_routes(), replan_memory=1.0)
    core.register_obstacles(LOWER_WALL, now=5.0)
    assert core.plan(START, GOAL, now=5.5).length > 15.0
    assert core.plan(START, GOAL, now=6.5).length < 10.5


def test_stamps_restarting_clear_the_layer():
    # A new run restarts sim time at 0: walls registered at t = 500 must not stay for 500 s.
    core = core_for(two_routes())
    core.register_obstacles(LOWER_WALL, now=500.0)
    assert core.plan(START, GOAL, now=1.0).length < 10.5


def test_register_counts_distinct_cells_on_the_map_and_ignores_the_rest():
    grid = two_routes()
    core = core_for(grid)
    pts = np.array([[6.01, 0.71], [6.02, 0.72], [6.51, 0.71], [-3.0, 0.5], [50.0, 50.0]])
    assert core.register_obstacles(pts, now=0.0) == 2
    assert core.register_obstacles(np.zeros((0, 2)), now=0.0) == 0


# --- errors and hard cases -------------------------------------------------------------------------------
def test_goal_inside_an_obstacle_or_off_the_map_is_an_error_not_a_crash():
    core = core_for(two_routes())
    inside = core.plan(START, (6.0, 3.0), now=0.0)
    assert inside.status == "error" and "obstacle" in inside.message and len(inside.poses) == 0
    off = core.plan(START, (30.0, 1.0), now=0.0)
    assert off.status == "error" and "off the map" in off.message
    start_off = core.plan((-5.0, 1.0), GOAL, now=0.0)
    assert start_off.status == "error" and "start" in start_off.message
    nan = core.plan((float("nan"), 1.0), GOAL, now=0.0)
    assert nan.status == "error"


def test_goal_on_registered_obstacles_is_no_path_not_an_error():
    core = core_for(two_routes())
    core.register_obstacles(wall(11.0, 0.5, 1.0), now=0.0)
    result = core.plan(START, GOAL, now=0.0)
    assert result.status == "no_path"


def test_start_pressed_against_a_wall_still_plans():
    grid = two_routes()
    core = core_for(grid)
    start = (1.0, 0.1)                 # 0.1 m from the bottom wall: inside the inflated band
    assert core.blocked(0.0)[tuple(grid.world_to_cell(start)[0])]
    result = core.plan(start, GOAL, now=0.0)
    assert result.ok, result.message
    np.testing.assert_allclose(result.poses[0, :2], start)
    assert "start moved" in result.message
    # Past the escape, the path keeps the robot clear of walls.
    assert min_clearance_along(grid, result.poses[1:]) >= RADIUS


def test_start_deep_inside_an_obstacle_is_an_error():
    result = core_for(two_routes()).plan((6.0, 3.25), GOAL, now=0.0)
    assert result.status == "error" and "start" in result.message


def test_unreachable_goal_is_no_path():
    scen = Scenario.model_validate({
        "name": "closed_room",
        "world": {"bounds": [0, 0, 8, 4], "walls": [{"from": [4, 0], "to": [4, 4]}]},
        "robot": {"start": [1, 2, 0]}, "goal": {"pose": [7, 2, 0]}})
    result = core_for(scen.planner_grid(0.05)).plan((1, 2), (7, 2), now=0.0)
    assert result.status == "no_path"


@pytest.mark.parametrize("resolution", [0.05, 0.1])
def test_the_papers_narrowest_passage_passes_and_a_narrower_one_does_not(resolution):
    def door(width: float) -> OccupancyGrid:
        return door_grid(width, resolution)

    wide = door(0.6)   # 0.1 m wider than the 0.5 m robot (the paper's crowded-room figure)
    result = core_for(wide).plan((1, 2), (7, 2), now=0.0)
    assert result.ok, result.message
    assert min_clearance_along(wide, result.poses) >= RADIUS - 1e-9
    assert core_for(door(0.45)).plan((1, 2), (7, 2), now=0.0).status == "no_path"


def door_grid(width: float, resolution: float = 0.05) -> OccupancyGrid:
    top = 2.0 + width / 2
    return Scenario.model_validate({
        "name": f"door_{width}",
        "world": {"bounds": [0, 0, 8, 4], "walls": [
            {"from": [4, 0], "to": [4, 2.0 - width / 2 - 0.05]},
            {"from": [4, top + 0.05], "to": [4, 4]}]},
        "robot": {"start": [1, 2, 0]}, "goal": {"pose": [7, 2, 0]}}).planner_grid(resolution)


@pytest.mark.parametrize("heading, width, passes", [(15.0, 0.62, True), (15.0, 0.52, False), (90.0, 0.62, False)])
def test_a_footprint_robot_is_blocked_by_the_width_it_sweeps_not_its_turning_circle(heading, width, passes):
    """Jackal-sized box (0.430 m wide, circumscribed radius 0.333 m): a 0.62 m door passes with its
    heading within 15 deg of the path (half-sweep 0.273 m); 0.52 m does not; held to the circumscribed
    circle (passage_heading 90) 0.62 m does not either. The path keeps lateral_radius from the walls."""
    robot = CFG.robot.model_copy(update={"footprint": [(0.254, 0.215), (-0.254, 0.215), (-0.254, -0.215),
                                                       (0.254, -0.215)], "passage_heading": heading})
    grid = door_grid(width)
    result = PlannerCore(grid, CFG.planner, robot).plan((1, 2), (7, 2), now=0.0)
    assert result.ok == passes, result.message
    if passes:
        assert min_clearance_along(grid, result.poses) >= robot.lateral_radius - 1e-9


def test_paths_keep_away_from_walls_where_there_is_room():
    # Start and goal 0.35 m from the bottom wall of a 3 m wide hall: the straight line between them is
    # collision-free but hugs the wall; the distance cost pulls the path out into the hall.
    scen = Scenario.model_validate({
        "name": "hall", "world": {"bounds": [0, 0, 12, 3]},
        "robot": {"start": [1, 0.35, 0]}, "goal": {"pose": [11, 0.35, 0]}})
    grid = scen.planner_grid(0.05)
    with_cost = core_for(grid).plan((1, 0.35), (11, 0.35), now=0.0)
    without = core_for(grid, cost_weight=0.0).plan((1, 0.35), (11, 0.35), now=0.0)
    assert with_cost.ok and without.ok
    np.testing.assert_allclose(without.poses[:, 1], 0.35, atol=0.05)   # no cost: the straight line
    # With the cost, the middle of the path runs where walls no longer cost anything.
    middle = with_cost.poses[(with_cost.poses[:, 0] > 4) & (with_cost.poses[:, 0] < 8)]
    assert len(middle) or with_cost.poses[:, 1].max() >= CFG.planner.cost_distance - 0.05
    assert with_cost.poses[:, 1].max() >= CFG.planner.cost_distance - 0.05
    assert with_cost.length < without.length + 1.0


def test_unknown_cells_follow_allow_unknown():
    grid = two_routes()
    data = grid.data.copy()
    cells = grid.world_to_cell([(11.0, 0.75)])[0]
    data[cells[0] - 3:cells[0] + 4, cells[1] - 3:cells[1] + 4] = UNKNOWN
    unknown_goal = OccupancyGrid(data, grid.resolution, grid.origin)
    assert core_for(unknown_goal, allow_unknown=True).plan(START, GOAL, now=0.0).ok
    refused = core_for(unknown_goal, allow_unknown=False).plan(START, GOAL, now=0.0)
    assert refused.status == "error" and "unknown" in refused.message


def test_default_scenario_plans_around_its_obstacles():
    from navlib import scenario

    scen = scenario.load("default")
    grid = scen.planner_grid(CFG.planner.resolution)
    result = core_for(grid).plan(scen.robot.start[:2], scen.goal.pose[:2], now=0.0)
    assert result.ok, result.message
    assert min_clearance_along(grid, result.poses) >= RADIUS
    assert result.length > 8.0   # not through the crate on the straight line


# --- centring ----------------------------------------------------------------------------------------------
def box_clearance(grid: OccupancyGrid, xy: np.ndarray, step: float = 0.01) -> float:
    """Least distance from the polyline ``xy`` (sampled every ``step``) to an occupied cell's square: the
    grid's occupied cells as boxes (``OccupancyGrid.occupied_boxes``) and ``navlib.distance``, independent
    of the planner's kernels."""
    pts = np.vstack([np.linspace(a, b, max(2, int(math.ceil(np.hypot(*(b - a)) / step)) + 1))
                     for a, b in zip(xy[:-1], xy[1:])])
    return float(distance_to_boxes(pts, grid.occupied_boxes()).min())


def even_door(cells: int, resolution: float = 0.1) -> OccupancyGrid:
    """A 6 x 4 m room split by a one-cell wall at x = 3 m with a door ``cells`` cells wide in it, the
    grid built cell by cell (no rasterizing): MRPB office01add's 0.6 m door is 6 cells of 0.1 m."""
    n_rows, n_cols = int(round(4 / resolution)), int(round(6 / resolution))
    data = np.zeros((n_rows, n_cols), np.int8)
    data[[0, -1], :] = OCCUPIED
    data[:, [0, -1]] = OCCUPIED
    wall = n_cols // 2
    data[:, wall] = OCCUPIED
    lo = n_rows // 2 - cells // 2
    data[lo:lo + cells, wall] = 0
    return OccupancyGrid(data, resolution)


def test_a_door_an_even_number_of_cells_wide_is_passed_through_its_middle():
    """Through a 0.6 m door of 0.1 m cells no cell centre is the middle: the grid path keeps 0.25 m on
    one side, under the 0.27 m behavior asks of a path (robot radius + min_margin); centred, 0.30 m on
    both. Off (centre_margin 0), the same plan keeps 0.25 m."""
    grid = even_door(6)
    start, goal = (1.0, 1.23), (5.0, 2.77)
    centred = core_for(grid).plan(start, goal, now=0.0)
    plain = core_for(grid, centre_margin=0.0).plan(start, goal, now=0.0)
    assert centred.ok and plain.ok
    assert box_clearance(grid, plain.poses[:, :2]) == pytest.approx(0.25, abs=1e-6)
    assert box_clearance(grid, centred.poses[:, :2]) == pytest.approx(0.30, abs=0.011)
    assert centred.length <= plain.length * 1.01
    # an odd door's middle is a cell centre already: nothing to gain, the plan keeps it
    odd = even_door(7)
    assert box_clearance(odd, core_for(odd).plan(start, goal, now=0.0).poses[:, :2]) == pytest.approx(0.35, abs=1e-6)


@needs_mrpb
def test_centring_never_brings_a_path_closer_to_a_wall_and_moves_it_at_most_a_cell():
    """Every MRPB test: the centred path's least distance to the map's occupied squares is no smaller
    than the grid path's, and every centred vertex lies within one cell of the grid path."""
    checked = 0
    for yaml_path in sorted(MRPB.glob("*/map.yaml")):
        grid = load_map_yaml(yaml_path)
        on, off = core_for(grid), core_for(grid, centre_margin=0.0)
        for (sx, sy, _), (gx, gy, _) in load_mrpb_tests(yaml_path.parent):
            a, b = off.plan((sx, sy), (gx, gy), 0.0), on.plan((sx, sy), (gx, gy), 0.0)
            assert a.ok and b.ok
            assert box_clearance(grid, b.poses[:, :2], 0.02) >= box_clearance(grid, a.poses[:, :2], 0.02) - 1e-3
            seg_a, seg_b = a.poses[:-1, :2], a.poses[1:, :2]
            d = seg_b - seg_a
            p = b.poses[:, None, :2]                   # every centred vertex against every grid segment
            t = np.clip(((p - seg_a) * d).sum(2) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
            gap = np.hypot(*np.moveaxis(seg_a + t[..., None] * d - p, 2, 0)).min(axis=1)
            assert gap.max() <= grid.resolution * 1.01, gap.max()
            checked += 1
    assert checked >= 20

"""BARN's planner conditions: ``planner: {map: none}`` (an empty map over the world) and the learned layer
(``planner.learn_from_laser``): what the laser hits is avoided, what it sees through is cleared, the rest
fades."""

from __future__ import annotations

import time

import numpy as np
import yaml

from navlib.scenario import Scenario
from schemas import Goal, LaserScan, LocalizerState, LocalizerStatus, Pose, Pose2D, ReplanReply, ReplanRequest, keys
from services.planner.core import PlannerCore
from services.runtime import load_config
from zenav.testing import ServiceProcess, wait_until

CFG = load_config()
WORLD = {"name": "block", "world": {"bounds": [0, 0, 12, 6], "boxes": [{"at": [6.0, 3.25], "size": [6.0, 3.5]}]},
         "robot": {"start": [1.0, 0.75, 0.0]}, "goal": {"pose": [11.0, 0.75, 0.0]},
         "planner": {"map": "none"}}
START, GOAL = (1.0, 0.75), (11.0, 0.75)
ANGLES = np.deg2rad(np.arange(-90.0, 90.01, 0.5))
RANGE_MIN, RANGE_MAX = 0.05, 30.0


def wall_scan(x: float = 6.0, y_top: float = 4.0) -> np.ndarray:
    """Ranges from a laser at START facing +x to a wall across the way at ``x`` from below the map's edge
    to ``y_top`` (inf where a beam misses it)."""
    r = (x - START[0]) / np.cos(ANGLES)
    y = START[1] + r * np.sin(ANGLES)
    return np.where((np.abs(ANGLES) < np.pi / 2 - 1e-6) & (y >= -0.6) & (y <= y_top), r, np.inf)


def learn(core: PlannerCore, ranges: np.ndarray, now: float) -> tuple[int, int]:
    return core.learn_scan((START[0], START[1], 0.0), ranges, ANGLES, RANGE_MIN, RANGE_MAX, now)


def max_y_near(poses: np.ndarray, x: float) -> float:
    """Where the path crosses x (the largest y of a vertex within 0.5 m of it, or of the crossing)."""
    xy = poses[:, :2]
    for a, b in zip(xy[:-1], xy[1:]):
        if (a[0] - x) * (b[0] - x) <= 0 and a[0] != b[0]:
            return float(a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0]))
    raise AssertionError("path does not cross x")


def test_map_none_is_an_empty_grid_over_the_world():
    scen = Scenario.model_validate(WORLD)
    grid = scen.planner_grid(0.1)
    assert (grid.data == 0).all()
    xmin, xmax, ymin, ymax = grid.extent
    assert xmin <= 0 and ymin <= 0 and xmax >= 12 and ymax >= 6
    # Nothing known: the plan runs straight through the (unseen) block's row.
    core = PlannerCore(grid, CFG.planner, CFG.robot)
    r = core.plan(START, GOAL, 0.0)
    assert r.ok and np.abs(r.poses[:, 1] - 0.75).max() < 1e-6


def test_learned_cells_are_avoided_then_fade_after_learned_memory():
    grid = Scenario.model_validate(WORLD).planner_grid(0.1)
    cfg = CFG.planner.model_copy(update={"learned_memory": 30.0})
    core = PlannerCore(grid, cfg, CFG.robot)
    marked, cleared = learn(core, wall_scan(), now=1.0)
    assert marked > 30 and cleared == 0
    r = core.plan(START, GOAL, 2.0)
    assert r.ok and max_y_near(r.poses, 6.0) > 4.0 + CFG.robot.radius
    assert core.learned_cells(30.9) > 0 and core.learned_cells(31.1) == 0
    r = core.plan(START, GOAL, 31.1)
    assert r.ok and max_y_near(r.poses, 6.0) < 1.0
    # Seen again: refreshed.
    learn(core, wall_scan(), now=40.0)
    assert core.learned_cells(69.0) > 0


def test_a_scan_that_sees_through_learned_cells_clears_them_before_they_fade():
    grid = Scenario.model_validate(WORLD).planner_grid(0.1)
    core = PlannerCore(grid, CFG.planner.model_copy(update={"learned_memory": 300.0}), CFG.robot)
    marked, _ = learn(core, wall_scan(), now=1.0)
    # The wall is gone: every beam that hit it now has no return.
    _, cleared = learn(core, np.full(len(ANGLES), np.inf), now=2.0)
    assert cleared == marked and core.learned_cells(2.0) == 0
    r = core.plan(START, GOAL, 2.0)
    assert r.ok and max_y_near(r.poses, 6.0) < 1.0
    # A laser whose dropouts read as no return (local_map.clear_on_max_range false): they clear nothing.
    strict = PlannerCore(grid, CFG.planner.model_copy(update={"learned_memory": 300.0}), CFG.robot,
                         clear_on_max_range=False)
    learn(strict, wall_scan(), now=1.0)
    assert learn(strict, np.full(len(ANGLES), np.inf), now=2.0)[1] == 0


def test_clearing_needs_the_beam_to_pass_the_cell_by_the_margin():
    """A wall seen again a little farther (range noise, a cell's rounding) is not cleared; one moved by
    twice ``learned_clear_margin`` is (the cells of the old wall, and only those)."""
    grid = Scenario.model_validate(WORLD).planner_grid(0.05)
    margin = CFG.planner.learned_clear_margin
    core = PlannerCore(grid, CFG.planner.model_copy(update={"learned_memory": 300.0}), CFG.robot)
    learn(core, wall_scan(x=6.0, y_top=2.0), now=1.0)
    before = core.learned_cells(1.0)
    _, cleared = learn(core, wall_scan(x=6.0 + margin / 2, y_top=2.0), now=2.0)
    assert cleared < 0.1 * before
    _, cleared = learn(core, wall_scan(x=6.0 + 2 * margin + 0.05, y_top=2.0), now=3.0)
    assert cleared >= 0.9 * before


def test_returns_on_the_maps_own_walls_are_not_learned_but_those_beside_them_are():
    """Within ``learned_map_tolerance`` of a static obstacle a return is the map's wall (seen from a pose
    a few cm off); farther out it is something the map does not show."""
    world = dict(WORLD, world={"bounds": [0, 0, 12, 6], "boxes": [{"at": [6.1, 2.0], "size": [0.2, 8.0]}]},
                 planner={"map": "same"})
    grid = Scenario.model_validate(world).planner_grid(0.05)
    tol = CFG.planner.learned_map_tolerance
    core = PlannerCore(grid, CFG.planner, CFG.robot)
    row, col = grid.world_to_cell(START)[0]
    face = grid.cell_to_world([[row, col + np.argmax(grid.data[row, col:] == 100)]])[0, 0] - grid.resolution / 2
    assert 5.9 <= face <= 6.0
    near, _ = learn(core, wall_scan(x=face - (tol - 0.05), y_top=5.0), now=1.0)
    assert near == 0
    far, _ = learn(core, wall_scan(x=face - (tol + 0.05), y_top=5.0), now=2.0)
    assert far > 30


def scan_then_replan(probe, stamp: float):
    """The wall scan at ``stamp``, then a replan request of that stamp; returns the reply's path. No pose
    at the scan's stamp is ever published: the request's start (the robot's pose at that stamp) places it."""
    probe.put(keys.SCAN, LaserScan(stamp=stamp, angle_min=float(ANGLES[0]), angle_increment=np.deg2rad(0.5),
                                   range_min=RANGE_MIN, range_max=RANGE_MAX, ranges=wall_scan().astype(np.float32)))
    req = ReplanRequest(stamp=stamp, start=Pose(x=START[0], y=START[1]), goal=Pose(x=GOAL[0], y=GOAL[1]),
                        obstacles=np.zeros((0, 2), np.float32))
    replies = list(probe.session.get(probe.keys.key(keys.PLANNER_REPLAN), payload=req.encode(), timeout=5.0))
    return ReplanReply.decode(replies[0].ok.payload.to_bytes()).path


def test_the_service_learns_each_scan_at_its_pose_and_replans_around_it(router, probe, tmp_path):
    path = tmp_path / "block.yaml"
    path.write_text(yaml.safe_dump(WORLD))
    probe.record(keys.PLAN)
    with ServiceProcess("planner", router.endpoint, "--scenario", str(path),
                        "--set", "planner.learn_from_laser=true", log_dir=tmp_path) as svc:
        probe.wait_alive("planner")
        probe.put(keys.POSE, Pose2D(stamp=1.0, pose=Pose(x=START[0], y=START[1])))
        probe.put(keys.GOAL, Goal(stamp=1.0, pose=Pose(x=GOAL[0], y=GOAL[1]), id="g"))
        first = probe.wait_for(keys.PLAN, lambda m: m.goal_id == "g", 10.0)
        assert first.ok and max_y_near(first.poses, 6.0) < 1.0, svc.log()
        deadline = time.monotonic() + 10.0
        stamp = 2.0
        while True:
            # The scan and the query travel separately: repeat until it landed.
            path = scan_then_replan(probe, stamp)
            assert path.ok, svc.log()
            if max_y_near(path.poses, 6.0) > 4.0:
                break
            assert time.monotonic() < deadline, svc.log()
            stamp += 0.1


def test_no_scan_is_learned_while_the_localizer_is_lost(router, probe, tmp_path):
    """At a wrong pose a scan would mark walls where there are none: while the localizer reports `lost`
    the planner's plans ignore the wall its scans show; once it tracks again, they go around it."""
    path = tmp_path / "block.yaml"
    path.write_text(yaml.safe_dump(WORLD))
    probe.record(keys.PLAN)

    def replan(stamp: float) -> np.ndarray:
        path = scan_then_replan(probe, stamp)
        assert path.ok
        return path.poses

    with ServiceProcess("planner", router.endpoint, "--scenario", str(path),
                        "--set", "planner.learn_from_laser=true", log_dir=tmp_path) as svc:
        probe.wait_alive("planner")
        probe.put(keys.LOCALIZER_STATUS, LocalizerStatus(stamp=0.5, state=LocalizerState.LOST))
        wait_until(lambda: "scans are not learned" in svc.log(), 10.0, "the planner hearing the localizer lost")
        stamp = 1.0
        for _ in range(8):                       # more rounds than the tracking test below ever needed
            assert max_y_near(replan(stamp), 6.0) < 1.0, svc.log()
            stamp += 0.1
        probe.put(keys.LOCALIZER_STATUS, LocalizerStatus(stamp=stamp, state=LocalizerState.TRACKING))
        wait_until(lambda: "learning from the laser again" in svc.log(), 10.0, "the planner hearing it track")
        deadline = time.monotonic() + 10.0
        while max_y_near(replan(stamp), 6.0) < 4.0:
            assert time.monotonic() < deadline, svc.log()
            stamp += 0.1

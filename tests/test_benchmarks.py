"""Benchmark loaders (BARN, MRPB), the BARN score and the per-run metrics (data in ../shared/data)."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from zenav.testing import SHARED_DATA

from zenav import benchmarks as bm
from zenav.bench import aggregate, parse_worlds, summary_markdown, SuiteOptions
from navlib.mapio import load_map_yaml
from zenav.metrics import NARROWED, corridor_offsets, mean_abs_accel, narrowed_offsets, run_metrics, unsafe_fraction
from navlib.scenario import Scenario, load

DATA = SHARED_DATA
needs_data = pytest.mark.skipif(not (DATA / "barn").is_dir(), reason=f"benchmark data not at {DATA}")


@needs_data
def test_barn_world_0_has_the_readme_geometry():
    s = bm.barn_scenario(DATA, 0)
    grid = np.load(DATA / "barn" / "barn_grids_30x30.npy")[0]
    cyl = s.circles()
    assert np.all(cyl[:, 2] == pytest.approx(0.075))
    # every grid cell becomes a cylinder at x = -4.425 + 0.15 r, y = 5.175 + 0.15 c
    r, c = np.nonzero(grid)
    expected = np.column_stack((-4.425 + 0.15 * r, 5.175 + 0.15 * c))
    d = np.hypot(cyl[None, :, 0] - expected[:, None, 0], cyl[None, :, 1] - expected[:, None, 1]).min(axis=1)
    assert d.max() < 1e-9
    # the start box: side walls at x = -0.075 and -4.425 for y in [0.075, 5.025], the back wall at y = 0.075
    box = cyl[cyl[:, 1] < 5.1]
    assert set(np.round(box[box[:, 1] > 0.1, 0], 3)) == {-0.075, -4.425}
    assert box[:, 1].min() == pytest.approx(0.075) and box[:, 1].max() == pytest.approx(5.025)
    back = box[np.isclose(box[:, 1], 0.075)]
    assert len(back) == 30 and back[:, 0].min() == pytest.approx(-4.425) and back[:, 0].max() == pytest.approx(-0.075)
    assert len(cyl) == len(expected) + 96          # no duplicated corner cylinders
    # task
    assert s.robot.start == pytest.approx((-2.25, 3.0, math.pi / 2))
    assert s.goal.pose[:2] == pytest.approx((-2.25, 13.0))
    assert s.goal.success_radius == 1.0 and s.time_limit == 100.0


@needs_data
def test_barn_world_file_agrees_with_the_loader():
    """The loader's cylinders are exactly the original Gazebo world's unit cylinders (world 0)."""
    import re
    import tarfile

    with tarfile.open(DATA / "barn" / "world_files.tar.xz") as tar:
        member = next(m for m in tar.getmembers() if m.name.endswith("/world_0.world"))
        text = tar.extractfile(member).read().decode()
    poses = re.findall(r"<model name='unit_cylinder[^']*'>\s*<pose[^>]*>([^<]*)</pose>", text)
    world = np.array([[float(v) for v in p.split()[:2]] for p in poses])
    ours = bm.barn_cylinders(DATA, 0)[:, :2]
    assert len(world) == len(ours)
    d = np.hypot(world[:, None, 0] - ours[None, :, 0], world[:, None, 1] - ours[None, :, 1]).min(axis=1)
    assert d.max() < 1e-6


@needs_data
def test_barn_splits_are_50_test_and_250_train():
    test, train = bm.barn_split(DATA, "test"), bm.barn_split(DATA, "train")
    assert len(test) == 50 and len(train) == 250
    assert test[:3] == [0, 6, 12] and test[-1] == 294
    assert not set(test) & set(train) and set(test) | set(train) == set(range(300))
    with pytest.raises(ValueError, match="split"):
        bm.barn_split(DATA, "validation")


@needs_data
def test_barn_reference_matches_the_published_stats():
    stats = bm.barn_stats(DATA)
    for i in (0, 1, 150, 299):
        ref = bm.barn_reference(DATA, i)
        assert ref.length == pytest.approx(stats[i]["path_len_m"], abs=2e-3)
        assert ref.t_opt == pytest.approx(stats[i]["optimal_time_s"], abs=2e-3)
        assert ref.path[0] == pytest.approx((-2.25, 3.0)) and ref.path[-1] == pytest.approx((-2.25, 13.0))


@needs_data
def test_barn_scenario_round_trips_through_a_file(tmp_path):
    s = bm.barn_scenario(DATA, 12, laser="paper", seed=3, noise=0.02)
    back = bm.write_scenario(s, tmp_path)
    assert Path(back.path).is_file()
    assert back.seed == 3 and back.laser.profile == "paper" and back.laser.noise == 0.02
    assert np.array_equal(back.circles(), s.circles())
    with pytest.raises(ValueError, match="outside"):
        bm.barn_scenario(DATA, 300)


def test_barn_score_formula():
    # T_opt 10 s: at or below k T_opt the score is capped at 1/k; above 8 T_opt it is 1/8; failures 0
    assert bm.barn_score(True, 5.0, 10.0, k=2) == pytest.approx(0.5)
    assert bm.barn_score(True, 30.0, 10.0, k=2) == pytest.approx(1 / 3)
    assert bm.barn_score(True, 30.0, 10.0, k=4) == pytest.approx(0.25)
    assert bm.barn_score(True, 50.0, 10.0, k=4) == pytest.approx(0.2)
    assert bm.barn_score(True, 500.0, 10.0, k=2) == pytest.approx(1 / 8)
    assert bm.barn_score(False, 25.0, 10.0, k=2) == 0.0


@needs_data
def test_mrpb_scenarios_one_per_test_with_the_partially_unknown_map_given_to_the_planner(tmp_path):
    scens = bm.mrpb_scenarios(DATA)
    by_name = {s.name: s for s in scens}
    # maze has three tests, track one; six_people has no map and is left out (and says so)
    assert {"mrpb_maze_1", "mrpb_maze_2", "mrpb_maze_3", "mrpb_track_1"} <= set(by_name)
    assert not any("six_people" in n for n in by_name)
    assert "six_people" in bm.mrpb_skipped(DATA)
    maze1 = by_name["mrpb_maze_1"]
    assert maze1.robot.start == pytest.approx((8.671, -12.264, 1.571))
    assert maze1.goal.pose == pytest.approx((2.881, 10.824, 3.142))
    assert maze1.planner.map == "same"
    pu = by_name["mrpb_office02_partially_unknown_1"]
    assert pu.robot.start == pytest.approx((-12.775, -5.447, 0.0))
    world = load_map_yaml(pu.resolve_path(pu.world.map))
    planner = pu.planner_grid(0.05)
    # the world holds obstacles the planner's map lacks (and never the other way round)
    assert ((world.data == 100) & (planner.data != 100)).sum() > 500
    assert not ((planner.data == 100) & (world.data != 100)).any()
    # the dynamic folders reuse their base map, named as static stand-ins
    dyn = by_name["mrpb_office02_dynamic-static_1"]
    assert Path(dyn.world.map).parent.name == "office02"
    # a time limit that leaves room for the detour the map forces
    straight = math.hypot(maze1.goal.pose[0] - maze1.robot.start[0], maze1.goal.pose[1] - maze1.robot.start[1])
    assert maze1.time_limit > 60 + 3 * straight / 0.5
    back = bm.write_scenario(pu, tmp_path)
    assert back.planner_grid(0.05).data.shape == planner.data.shape


def test_missing_data_says_where_to_get_it(tmp_path):
    with pytest.raises(bm.BenchmarkDataError, match="docs/benchmarks.md"):
        bm.barn_scenario(tmp_path, 0)


# --- metrics -------------------------------------------------------------------------------------------
def _result(traj, **kw):
    base = dict(success=True, collisions=0, collision_points=[], timeout=False, reason="succeeded", time=0.0,
                path_length=0.0, behavior_switches=0, lockstep_timeouts=0, wall_time=1.0)
    base.update(kw)
    traj = np.asarray(traj, dtype=np.float64)
    base["time"] = float(traj[-1, 0] - traj[0, 0])
    return SimpleNamespace(trajectory=traj.tolist(), **base)


def test_safety_and_smoothness_metrics():
    t = np.arange(0, 1.01, 0.1)
    clearance = np.where(t < 0.45, 0.05, 0.3)       # the first 0.5 s of the 1 s closer than 0.1 m
    assert unsafe_fraction(t, clearance, 0.1) == pytest.approx(0.5)
    v = np.minimum(t * 0.5, 0.25)                    # accelerates at 0.5 m/s^2 to 0.25 m/s, then steady
    assert mean_abs_accel(t, v) == pytest.approx(0.25 / 1.0)


@pytest.mark.parametrize("y, narrowed", [(1.3, 0.0), (1.0, 0.3), (1.5, 0.2)])
def test_the_narrowed_offset_is_from_the_middle_of_what_the_furniture_leaves(y, narrowed):
    """A 2 m corridor whose lower 0.6 m a desk takes from x = 4 to 6 m: the middle of the 1.4 m left is
    y = 1.3. A robot driving along y the whole way is measured from it only beside the desk (the cylinder
    taking 0.04 m, less than NARROWED, is no narrowing), while the corridor offset counts it from y = 1."""
    s = Scenario.model_validate({
        "name": "desk", "world": {"bounds": [0, 0, 10, 2], "boxes": [{"at": [5.0, 0.3], "size": [2.0, 0.6]}],
                                  "cylinders": [{"at": [8.0, 2.16], "radius": 0.2}]},
        "robot": {"start": [0.5, y, 0.0]}, "goal": {"pose": [9.5, y, 0.0]},
        "corridors": [{"from": [1, 1], "to": [9, 1], "width": 2.0}]})
    assert 0.04 < NARROWED
    xs = np.arange(1.0, 9.0, 0.01)
    xy = np.column_stack((xs, np.full_like(xs, y)))
    rows, off = narrowed_offsets(xy, s)
    assert len(off) == pytest.approx(200, abs=2)             # the 2 m beside the desk, every 1 cm
    assert np.all((xy[rows, 0] >= 3.99) & (xy[rows, 0] <= 6.01))
    assert np.allclose(off, narrowed, atol=1e-9)
    assert np.allclose(corridor_offsets(xy, s), abs(y - 1.0))


def test_corridor_offset_and_barn_scores_from_a_run():
    s = Scenario.model_validate({
        "name": "corr", "world": {"bounds": [0, 0, 10, 2]}, "robot": {"start": [0.5, 1.0, 0.0]},
        "goal": {"pose": [9.5, 1.0, 0.0]}, "corridors": [{"from": [1, 1], "to": [9, 1], "width": 2.0}]})
    t = np.arange(0, 10.0, 0.1)
    x = 0.5 + 0.9 * t
    y = 1.0 + 0.2 * np.sin(t)                        # wanders up to 0.2 m off the centre line
    traj = np.column_stack((t, x, y, np.zeros_like(t), np.full_like(t, 0.9), np.zeros_like(t), np.full_like(t, 0.5)))
    m = run_metrics(_result(traj), s, t_opt=2.0)
    assert 0.1 < m.corridor_offset_mean < 0.2 and m.corridor_offset_max == pytest.approx(0.2, abs=0.01)
    assert m.success and not m.collision and m.unsafe_fraction == 0.0
    assert m.barn_score_k2 == pytest.approx(2.0 / min(max(m.time, 4.0), 16.0))
    assert m.barn_score_k4 == pytest.approx(2.0 / min(max(m.time, 8.0), 16.0))
    # outside any corridor: no offset figure
    assert len(corridor_offsets(np.array([[0.2, 1.0]]), s)) == 0
    # a collision is never a success, and scores 0
    hit = run_metrics(_result(traj, collisions=1, collision_points=[[3.0, 1.0]]), s, t_opt=2.0)
    assert not hit.success and hit.collision and hit.barn_score_k2 == 0.0


def test_summary_aggregates_rates_over_all_runs():
    s = load("default")
    t = np.arange(0, 5.0, 0.1)
    traj = np.column_stack((t, t, np.ones_like(t), 0 * t, 0 * t + 1, 0 * t, 0 * t + 0.5))
    ok = run_metrics(_result(traj), s, controller="dwa")
    bad = run_metrics(_result(traj, success=False, timeout=True, reason="time limit"), s, controller="dwa")
    a = aggregate([ok, bad])
    assert a["success"] == 0.5 and a["timeout"] == 0.5 and a["collision"] == 0.0
    md = summary_markdown([ok, bad], "x", SuiteOptions(controllers=("dwa",)), 10.0)
    assert "| dwa | 2 | 50 % |" in md and "time limit" in md
    assert parse_worlds("1-3,7") == [1, 2, 3, 7]


def test_a_reported_arrival_counts_only_where_the_truth_ends_near_the_goal():
    """The behavior declares success from its own pose estimate; a run is a success only if the
    simulator's truth ends within the goal's tolerance plus ARRIVAL_SLACK (a lost localizer's arrival is
    a failure with the miss in the reason)."""
    from navlib.scenario import GoalSpec
    from zenav.run import ARRIVAL_SLACK, RunResult, judge_arrival

    def run(x: float) -> RunResult:
        r = RunResult(scenario="s", mode="lockstep", success=True, reason="goal reached")
        r.trajectory = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [9.0, x, 0.0, 0.0, 0.0, 0.0, 1.0]]
        return r

    goal = GoalSpec(pose=(10.0, 0.0, 0.0), tolerance=0.3)
    near, far = run(10.0 - 0.3 - ARRIVAL_SLACK + 0.01), run(10.0 - 0.3 - ARRIVAL_SLACK - 0.01)
    judge_arrival(near, goal)
    judge_arrival(far, goal)
    assert near.success and not near.failed
    assert not far.success and far.failed and "stopped 0.46 m from it" in far.reason


def _recorded(xs: list[float], collide_at: int | None = None):
    """A recorder's worth of truth: the robot on the x axis at ``xs``, one step per 0.1 s."""
    from types import SimpleNamespace

    from schemas import Pose, SimTruth

    truth = [SimTruth(stamp=0.1 * i, step=i, pose=Pose(x=x, y=0.0, yaw=0.0), clearance=0.5, scan_seq=i,
                      collisions=int(collide_at is not None and i >= collide_at)) for i, x in enumerate(xs)]
    return SimpleNamespace(truth=truth, states=[], poses=[], world_resets=[])


def test_switches_and_modules_follow_the_decisions_of_the_run_by_scan_not_by_stamp():
    """Under ``realistic`` the decision on scan k is stamped a latency (one step) before step k. A judge or
    a time limit ending the run at step 3 keeps the decisions on scans 0-3: the one on scan 4, stamped like
    step 3, is after the end; and each step's row carries the module decided on that step's scan. A run
    ended by a decision keeps the decisions stamped up to it."""
    from navlib.scenario import GoalSpec
    from schemas import BehaviorState, Module
    from zenav.run import RunResult, _finish

    mods = [Module.GTM, Module.GTM, Module.FSTM, Module.FSTM, Module.GTM, Module.FSTM]
    states = [BehaviorState(stamp=max(0.0, 0.1 * (k - 1)), module=m, scan_seq=k) for k, m in enumerate(mods)]
    rec = _recorded([7.0, 8.0, 8.95, 9.05, 9.5, 9.8])
    rec.states = states
    judged = RunResult(scenario="s", mode="lockstep")
    _finish(judged, rec, None, GoalSpec(pose=(10.0, 0.0, 0.0), tolerance=0.3, success_radius=1.0))
    assert len(judged.trajectory) == 4 and judged.behavior_switches == 1      # GTM -> FSTM on scan 2 only
    # each step shows the decision on its own scan (by stamp, step 1 would show scan 2's FSTM)
    assert judged.modules == ["GTM", "GTM", "FSTM", "FSTM"]
    assert judged.module_time == pytest.approx({"GTM": 0.2, "FSTM": 0.1})
    late = RunResult(scenario="s", mode="lockstep", timeout=True)                 # the time limit at 0.3 s
    _finish(late, rec, 0.3, GoalSpec(pose=(20.0, 0.0, 0.0), tolerance=0.3))
    assert len(late.trajectory) == 4 and late.behavior_switches == 1
    ended = RunResult(scenario="s", mode="lockstep", success=True)
    _finish(ended, rec, 0.35, GoalSpec(pose=(8.0, 0.0, 0.0), tolerance=5.0))
    assert ended.behavior_switches == 2                                        # scans 0-4: stamps <= 0.35


def test_a_success_radius_ends_the_run_at_the_first_true_step_inside_it():
    """BARN's judge: the run is a success at the first step the true centre is within the radius, even
    if the stack goes on (and here hits something afterwards); a stack that stops outside it fails."""
    from navlib.scenario import GoalSpec
    from zenav.run import RunResult, _finish

    goal = GoalSpec(pose=(10.0, 0.0, 0.0), tolerance=0.3, success_radius=1.0)
    passing = RunResult(scenario="s", mode="lockstep", failed=True, reason="stuck")
    _finish(passing, _recorded([7.0, 8.0, 8.95, 9.05, 9.5, 9.8], collide_at=5), 0.5, goal)
    assert passing.success and not passing.failed and passing.collisions == 0
    assert len(passing.trajectory) == 4 and abs(passing.time - 0.3) < 1e-9     # 9.05 is the first inside
    assert "success radius" in passing.reason

    short = RunResult(scenario="s", mode="lockstep", success=True, reason="goal reached")
    _finish(short, _recorded([7.0, 8.0, 8.9, 8.95]), 0.3, goal)      # believed itself there at 8.95
    assert not short.success and short.failed and "stopped 1.05 m from it" in short.reason

    late = RunResult(scenario="s", mode="lockstep", timeout=True, reason="time limit")
    _finish(late, _recorded([7.0, 8.0, 8.5, 9.5]), None, goal, time_limit=0.25)   # inside at 0.3 s
    assert not late.success and late.timeout

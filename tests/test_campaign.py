"""Campaigns: ``--shard K/N`` slices, ``--jobs N`` in parallel with the serial run's results, and
``zenav bench merge`` joining shard folders into the table of one run."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from navlib.scenario import Scenario
from zenav import campaign
from zenav.bench import Case, SuiteOptions, run_suite

# Wall-clock-dependent columns, and the re-run command (it names the folder the run wrote its scenario
# file to); everything else of a lockstep run is determined by scenario and seed.
WALL = {"wall_time", "speedup", "command"}


def test_shards_partition_the_runs_and_spread_over_them():
    total = 11
    slices = [campaign.shard_indices(total, (k, 3)) for k in range(3)]
    assert sorted(i for s in slices for i in s) == list(range(total))
    assert slices[1] == [1, 4, 7, 10]
    assert campaign.shard_indices(total, None) == list(range(total))


@pytest.mark.parametrize("bad", ["3/3", "-1/2", "1/0", "a/b", "2"])
def test_bad_shards_are_refused(bad):
    with pytest.raises(argparse.ArgumentTypeError):
        campaign.parse_shard(bad)


def _fake_shard(path: Path, suite: str, total: int, indices: list[int]) -> None:
    path.mkdir(parents=True)
    (path / "results.json").write_text(json.dumps([{"scenario": f"c{i}", "controller": "kang2008", "seed": 0,
                                                    "success": True, "collision": False, "timeout": False,
                                                    "reason": "", "time": 1.0 + i, "path_length": 1.0,
                                                    "min_clearance": 0.5, "unsafe_fraction": 0.0,
                                                    "mean_abs_accel": 0.1, "corridor_offset_mean": None,
                                                    "corridor_offset_max": None, "behavior_switches": 0,
                                                    "collisions": 0, "lockstep_timeouts": 0, "wall_time": 1.0,
                                                    "speedup": 1.0} for i in indices]))
    (path / campaign.MANIFEST).write_text(json.dumps({
        "suite": suite, "total": total, "shard": None, "indices": indices, "controllers": ["kang2008"],
        "seeds": 1, "runs": 1, "safety_distance": 0.3, "groups": {f"c{i}": "g" for i in indices}}))


def test_merge_refuses_slices_of_different_campaigns_and_runs_twice(tmp_path):
    _fake_shard(tmp_path / "a", "paper", 4, [0, 2])
    _fake_shard(tmp_path / "b", "mrpb", 4, [1, 3])
    _fake_shard(tmp_path / "c", "paper", 4, [2])
    with pytest.raises(ValueError, match="different campaign"):
        campaign.merge([tmp_path / "a", tmp_path / "b"], tmp_path / "out")
    with pytest.raises(ValueError, match="also in another"):
        campaign.merge([tmp_path / "a", tmp_path / "c"], tmp_path / "out")
    _fake_shard(tmp_path / "d", "paper", 4, [1, 3])
    rows = campaign.merge([tmp_path / "d", tmp_path / "a"], tmp_path / "out")
    assert [r.scenario for r in rows] == ["c0", "c1", "c2", "c3"]
    assert math.isnan(rows[0].corridor_offset_mean)


def tiny_cases() -> list[Case]:
    """Three short lockstep runs: an empty 5 x 3 m room, goals 1.5..2.5 m ahead (a box in the last)."""
    cases = []
    for k, (gx, boxes) in enumerate(((2.0, []), (2.5, []), (3.0, [{"at": [2.0, 1.9], "size": [0.4, 0.4]}]))):
        cases.append(Case(Scenario.model_validate({
            "name": f"tiny{k}", "world": {"bounds": [0, 0, 5, 3], "boxes": boxes},
            "robot": {"start": [0.5, 1.5, 0.0]}, "goal": {"pose": [gx, 1.5, 0.0]}, "time_limit": 30}), None, "tiny"))
    return cases


def _rows(path: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL} for r in json.loads((path / "results.json").read_text())]


def _tables(path: Path) -> list[str]:
    """The summary's table rows without the sim/wall column."""
    return [line.rsplit("|", 2)[0] for line in (path / "summary.md").read_text().splitlines()
            if line.startswith("| ")]


@pytest.mark.integration
@pytest.mark.slow               # 35 s of campaigns, the default run's longest test: `make test-slow` runs it
@pytest.mark.timeout(280)
def test_parallel_shards_merge_into_the_serial_runs_table(tmp_path):
    cases = tiny_cases()
    serial = SuiteOptions(out=tmp_path / "serial", pictures=False)
    rows = run_suite(cases, serial, suite_name="tiny", quiet=True)
    assert all(r.success for r in rows), [r.reason for r in rows]
    # Shard 0/2 holds runs 0 and 2 and runs them two at a time; shard 1/2 holds run 1.
    for k in range(2):
        opts = SuiteOptions(out=tmp_path / f"shard{k}", pictures=False)
        run_suite(cases, opts, suite_name="tiny", quiet=True, jobs=2, shard=(k, 2))
    assert [r["scenario"] for r in _rows(tmp_path / "shard0")] == ["tiny0", "tiny2"]
    campaign.merge([tmp_path / "shard1", tmp_path / "shard0"], tmp_path / "merged")
    assert _rows(tmp_path / "merged") == _rows(tmp_path / "serial")
    merged = json.loads((tmp_path / "merged" / "results.json").read_text())
    assert [r["command"].split()[3].startswith(str(tmp_path / f"shard{i % 2}")) for i, r in enumerate(merged)] \
        == [True] * 3          # each merged row still re-runs from its shard's scenario file
    assert _tables(tmp_path / "merged") == _tables(tmp_path / "serial")


def test_compare_puts_campaigns_side_by_side_over_their_common_cases(tmp_path):
    _fake_shard(tmp_path / "ideal", "paper", 3, [0, 1, 2])
    _fake_shard(tmp_path / "real", "paper", 2, [0, 1])            # c2 was not run here
    rows = json.loads((tmp_path / "real" / "results.json").read_text())
    rows[1].update(success=False, collision=True)                 # c1 collided under the realistic conditions
    (tmp_path / "real" / "results.json").write_text(json.dumps(rows))
    table = campaign.compare([f"{tmp_path / 'ideal'}=ideal", str(tmp_path / "real")]).splitlines()
    assert table[0].startswith("2 cases, 2 (case, seed) pairs")
    ideal = next(line for line in table if line.startswith("| ideal | kang2008 |"))
    real = next(line for line in table if line.startswith("| real | kang2008 |"))
    assert ideal.split(" | ")[2:5] == ["2", "100 %", "0 %"]       # c2, run only under ideal, is left out
    assert real.split(" | ")[2:5] == ["2", "50 %", "50 %"]
    with pytest.raises(ValueError, match="no results.json"):
        campaign.compare([str(tmp_path / "nothing")])


def test_a_campaign_compiles_the_services_kernels_before_its_first_run():
    """``warm_kernels`` (run by ``run_suite`` before any run, and by the test session before any test)
    compiles the kernels each service calls first (the simulator's laser, the behavior cycle's, the
    planner's, the localizer's) into numba's disk cache, so a service started after it loads each of
    them from the cache and compiles none."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    warm = subprocess.run([sys.executable, "-c", "from zenav.bench import warm_kernels; warm_kernels()"],
                          capture_output=True, text=True, timeout=300, cwd=root)
    assert warm.returncode == 0, warm.stderr
    code = ("import importlib\n"
            "from zenav.bench import KERNEL_MODULES\n"
            "from navlib import distance as d, footprint as f, raycast as r\n"
            "from services.behavior.modules import kernels as b\n"
            "from services.localizer import kernels as l\n"
            "from services.planner import search as p\n"
            "for m in KERNEL_MODULES: importlib.import_module(m).warm_up()\n"
            "kernels = [d._nearest_gaps, f._points_inside, f._collision_time, r._cast, r._file_segments,\n"
            "           b.nearest_per_bin, b.nearest_ahead, b.gap_positions, b.adjust_path,\n"
            "           l.endpoint_distances, p.landmarks, p.astar, p.smooth]\n"
            "print([k.__name__ for k in kernels if k.stats.cache_misses or not k.stats.cache_hits])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


def test_a_run_stopped_at_its_first_contact_says_so(tmp_path):
    """A person walking head-on into the robot (people do not yield by default): the suite stops the run
    at the contact and the row says why, not "interrupted"."""
    case = Case(Scenario.model_validate({
        "name": "rammed", "world": {"bounds": [0, 0, 6, 3]},
        "moving": [{"radius": 0.3, "speed": 1.5, "waypoints": [[5.0, 1.5], [0.2, 1.5]]}],
        "robot": {"start": [0.8, 1.5, 0.0]}, "goal": {"pose": [5.5, 1.5, 0.0]}, "time_limit": 20}), None, "ram")
    rows = run_suite([case], SuiteOptions(out=tmp_path / "ram", pictures=False), suite_name="ram", quiet=True)
    assert rows[0].collision and not rows[0].success
    assert "the run ended at the first contact" in rows[0].reason and "interrupted" not in rows[0].reason


@pytest.mark.integration
def test_a_timeout_ends_at_the_time_limit_not_where_the_launcher_noticed_it(tmp_path):
    """A goal too far for the limit: the run's last row is the last step within the limit, whatever the
    launcher's polling saw after it, so a timed-out lockstep run repeats row for row."""
    from navlib import scenario as scenario_mod
    from zenav.run import StackOptions, run_scenario
    from zenav.testing import free_port

    scen = scenario_mod.load("paper_a_corridor")
    scen = scen.model_copy(update={"time_limit": 3.0})
    result = run_scenario(scen, StackOptions(mode="lockstep", port=free_port(), log_dir=tmp_path / "logs"))
    assert result.timeout and not result.success, result.reason
    t = [row[0] for row in result.trajectory]
    # Rows every laser period (0.1 s) from the start: the last within the limit, none after it.
    assert t[-1] - t[0] <= 3.0 + 1e-9
    assert t[-1] - t[0] > 3.0 - 0.1 - 1e-9


@pytest.mark.parametrize("conditions, profile, pose", [("realistic", None, None), ("ideal", "jackal", "odom")])
def test_the_rerun_command_gives_zenav_up_the_runs_own_configuration(tmp_path, conditions, profile, pose):
    """Each row carries the ``zenav up`` command that repeats it: the scenario file the bench wrote, and
    the case's own config items (a BARN challenge case's no-map, odometry-pose items), the suite's and
    the controller, in the bench's order, so every service gets the same configuration."""
    import shlex

    from navlib import scenario as scenario_mod
    from zenav import benchmarks
    from zenav.bench import RunSpec, rerun_command, stack_options
    from zenav.cli import build_parser, up_options
    from zenav.run import stack_overrides

    scen = benchmarks.write_scenario(scenario_mod.load("paper_b_utrap").model_copy(update={"seed": 3}), tmp_path / "s3")
    case = Case(scen, None, "x", ("planner.learn_from_laser=true", "sim.pose_source=odom"))
    opts = SuiteOptions(out=tmp_path, config=str(tmp_path / "my config.yaml"), overrides=["behavior.k2=0.3"],
                        conditions=conditions, robot_profile=profile, pose=pose)
    bench = stack_options(RunSpec(case, "dwa", 3, 0), opts, 0)
    argv = shlex.split(rerun_command(scen, bench))
    assert argv[:2] == ["zenav", "up"]
    args = build_parser().parse_args(argv[1:])
    up = up_options(args, tmp_path / "logs")
    again = scenario_mod.load(args.scenario)
    assert again.seed == 3 and again.model_dump(exclude={"path"}) == scen.model_dump(exclude={"path"})
    assert stack_overrides(again, up) == stack_overrides(scen, bench)
    assert stack_overrides(scen, bench)[-4:] == [*case.overrides, "behavior.k2=0.3", "behavior.controller=dwa"]
    assert (up.config, up.mode, up.controller) == (bench.config, "lockstep", None)

"""Whole-stack speed: a scenario through the five real processes, lockstep and realtime, side by side.

Prints, per mode: wall time of the run (goal sent to goal reached), simulated time, simulated seconds
per wall second, and the launch overhead (processes up and the goal planned), median and range over
the runs.

    .venv/bin/python bench/bench_stack.py [--scenario default] [--runs 5] [--realtime-runs 1]
    .venv/bin/python bench/bench_stack.py --compare paper barn mrpb --baseline 03157e7 [--data DIR] [--passes 3]

``--compare``: lockstep sim/wall of our controller on a suite's cases (paper: its four scenarios; barn:
train worlds 5, 125, 245; mrpb: the first test of four maps), today's code against the ``--baseline``
commit (checked out into a temporary git worktree and run as its own processes), runs interleaved
old/new so both see the same machine load. Old and new run the same world (the baseline's: ideal
conditions, pose from truth); a third column runs today's code under the scenario's own conditions
(realistic, pose from the localizer where there is a map). sim/wall counts from the start of the run
to arrival. ``--passes N`` runs each suite N times, old and new interleaved, and prints per case the median
of the N ratios (the summed row sums over every pass): on a shared machine one pass moves by 20 %.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from navlib import scenario as scenario_mod
from zenav.run import StackOptions, run_scenario
from zenav.testing import free_port


def measure(scen, mode: str, runs: int) -> list[dict]:
    rows = []
    for _ in range(runs):
        t0 = time.monotonic()
        r = run_scenario(scen, StackOptions(mode=mode, port=free_port(), log_dir=Path(tempfile.mkdtemp())))
        total = time.monotonic() - t0
        rows.append({"ok": r.success, "sim": r.time, "wall": r.wall_time, "total": total,
                     "speed": r.speedup, "timeouts": r.lockstep_timeouts})
    return rows


def describe(name: str, rows: list[dict]) -> str:
    def stat(key):
        vals = [r[key] for r in rows]
        return f"{statistics.median(vals):6.2f} ({min(vals):.2f}..{max(vals):.2f})"
    ok = sum(r["ok"] for r in rows)
    return (f"{name:<9} runs {len(rows)} ok {ok}  sim s {stat('sim')}  wall s {stat('wall')}  "
            f"sim/wall {stat('speed')}  whole command s {stat('total')}")


BASELINE_RUN = """
import json, sys, tempfile
from pathlib import Path
from navlib import scenario
from zenav.run import StackOptions, run_scenario
from zenav.testing import free_port
r = run_scenario(scenario.load(sys.argv[1]), StackOptions(mode="lockstep", port=free_port(),
                 log_dir=Path(tempfile.mkdtemp())))
print(json.dumps({"ok": r.success, "sim": r.time, "wall": r.wall_time}))
"""


PRECOMPILE = """
import importlib
for mod, fn in (("services.behavior.modules.kernels", "warm_up"), ("services.planner.search", "warm_up")):
    try:
        getattr(importlib.import_module(mod), fn)()
    except (ImportError, AttributeError):
        pass
try:
    import numpy as np
    from navlib.raycast import SegmentCaster
    SegmentCaster(np.array([[0.0, 0.0, 1.0, 1.0]])).cast(0.0, 0.5, np.array([[1.0, 0.0]]), 5.0)
except ImportError:
    pass
"""


def compare_cases(suite: str, data: str) -> list:
    from zenav import benchmarks as bm

    if suite == "paper":
        return [scenario_mod.load(n) for n in scenario_mod.builtin_names() if n.startswith("paper_")]
    if suite == "barn":
        return [bm.barn_scenario(data, i) for i in (5, 125, 245)]
    if suite == "mrpb":
        by_map: dict[str, object] = {}
        for s in bm.mrpb_scenarios(data):
            by_map.setdefault(s.name.rsplit("_", 1)[0], s)
        return list(by_map.values())[:4]
    raise SystemExit(f"--compare: unknown suite {suite!r} (paper, barn, mrpb)")


def old_compatible(scen):
    """The scenario as the baseline commit can read it: without the fields added since (the robot profile
    and anything else equal to its default), so old and new run the same world."""
    import yaml

    data = yaml.safe_load(Path(scen.path).read_text())
    robot = data.get("robot", {})
    if robot.get("profile") is None:
        robot.pop("profile", None)
    path = Path(tempfile.mkdtemp()) / Path(scen.path).name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return scenario_mod.load(str(path))


def compare(suites: list[str], baseline: str, data: str, passes: int = 1) -> None:
    import json
    import os
    import shutil

    from zenav import benchmarks as bm

    root = Path(__file__).resolve().parents[1]
    tree = Path(tempfile.mkdtemp(prefix="zenav-baseline-")) / "tree"
    subprocess.run(["git", "worktree", "add", "--detach", str(tree), baseline], cwd=root, check=True,
                   capture_output=True)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    try:
        # The fresh worktree compiles its numba kernels on first use (over a minute on a loaded machine,
        # longer than the launcher waits for the services): compile them first, then one discarded run each.
        subprocess.run([sys.executable, "-c", PRECOMPILE], cwd=tree, env=env, check=True)
        subprocess.run([sys.executable, "-c", PRECOMPILE], cwd=root, check=True)
        warm = bm.write_scenario(scenario_mod.load("default"), Path(tempfile.mkdtemp()))
        subprocess.run([sys.executable, "-c", BASELINE_RUN, warm.path], cwd=tree, env=env, capture_output=True)
        run_scenario(warm, StackOptions(mode="lockstep", port=free_port(), log_dir=Path(tempfile.mkdtemp())))
        print(f"{'suite':6s} {'case':34s} {'old sim/wall':>13s} {'new sim/wall':>13s} {'new, realistic':>15s}"
              + (f"   (median of {passes} passes, old and new interleaved)" if passes > 1 else ""))
        for suite in suites:
            sums = {k: [0.0, 0.0] for k in ("old", "new", "real")}
            cases = [bm.write_scenario(scen, Path(tempfile.mkdtemp())) for scen in compare_cases(suite, data)]
            per_case: dict[str, dict[str, list]] = {c.name: {"old": [], "new": [], "real": []} for c in cases}
            for _ in range(passes):
                for real_scen in cases:
                    scen = old_compatible(real_scen)
                    out = subprocess.run([sys.executable, "-c", BASELINE_RUN, scen.path], cwd=tree, env=env,
                                         capture_output=True, text=True)
                    if out.returncode != 0:
                        raise SystemExit(f"baseline run failed:\n{out.stderr[-2000:]}")
                    rows = {"old": json.loads(out.stdout.strip().splitlines()[-1])}
                    # The same file under the old code's world (ideal conditions, pose from truth), then the
                    # scenario as it is today (realistic conditions, the default pose source).
                    for key, s_, opts in (("new", scen, {"conditions": "ideal", "pose": "truth"}),
                                          ("real", real_scen, {})):
                        r = run_scenario(s_, StackOptions(mode="lockstep", port=free_port(),
                                                          log_dir=Path(tempfile.mkdtemp()), **opts))
                        rows[key] = {"ok": r.success, "sim": r.time, "wall": r.wall_time}
                    for key, row in rows.items():
                        sums[key][0] += row["sim"]
                        sums[key][1] += row["wall"]
                        per_case[real_scen.name][key].append(row)
            for name, got in per_case.items():
                def mark(rows):
                    ok = all(r["ok"] for r in rows)
                    return f"{statistics.median(r['sim'] / r['wall'] for r in rows):6.1f}x{'' if ok else ' FAIL'}"
                print(f"{suite:6s} {name:34s} {mark(got['old']):>13s} {mark(got['new']):>13s} "
                      f"{mark(got['real']):>15s}", flush=True)
            print(f"{suite:6s} {'all (sim / wall summed)':34s} " + " ".join(
                f"{sums[k][0] / sums[k][1]:{w}.1f}x" for k, w in (("old", 12), ("new", 12), ("real", 14))))
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=root, capture_output=True)
        shutil.rmtree(tree.parent, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--runs", type=int, default=5, help="lockstep runs (default 5)")
    ap.add_argument("--realtime-runs", type=int, default=1, help="realtime runs (default 1)")
    ap.add_argument("--compare", nargs="+", metavar="SUITE", help="paper, barn, mrpb: old vs new lockstep")
    ap.add_argument("--baseline", default="03157e7", help="commit to compare against (default 03157e7)")
    ap.add_argument("--data", default=None, help="folder with barn/ and mrpb/ (default $ZENAV_DATA)")
    ap.add_argument("--passes", type=int, default=1, help="--compare: run each suite this many times, old and "
                                                          "new interleaved; per case the median (default 1)")
    args = ap.parse_args()
    scen = scenario_mod.load(args.scenario)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={len(__import__('os').sched_getaffinity(0))}"
          f" python {platform.python_version()}  commit {commit}  date {time.strftime('%Y-%m-%d')}")
    if args.compare:
        from zenav.testing import SHARED_DATA

        compare(args.compare, args.baseline, args.data or str(SHARED_DATA), args.passes)
        return
    print(f"scenario {scen.name}")
    print(describe("lockstep", measure(scen, "lockstep", args.runs)))
    if args.realtime_runs:
        print(describe("realtime", measure(scen, "realtime", args.realtime_runs)))


if __name__ == "__main__":
    main()
